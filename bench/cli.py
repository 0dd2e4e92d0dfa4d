"""`mortar bench table1` and `mortar bench scaling`: the benchmark subcommands."""

from __future__ import annotations

import argparse
import shlex
import sys

from planner.fields import InputError, Problem


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmarks: the paper's Table I, scaling",
                       description="Measure the solvers against the exact optimum (table1) "
                                   "and against problem size (scaling).")
    bsub = p.add_subparsers(dest="bench_command", metavar="BENCHMARK")
    p.set_defaults(handler=lambda _a: (p.print_help(), 2)[1])

    t = bsub.add_parser("table1", help="optimality gaps on random paper-size missions",
                        description="N seeded random missions of paper_mission1's size × the "
                                    "paper's five criteria; exact optimum by CP-SAT; gaps, raw "
                                    "ratios and planning times of gpgp and the auction, beside "
                                    "the paper's Table I. Every plan is checked.")
    t.add_argument("--seed", type=int, default=1, help="base seed of the mission set (default 1)")
    t.add_argument("--missions", type=int, default=20, metavar="N", help="default 20")
    t.add_argument("--time-limit", type=float, default=60.0, metavar="T",
                   help="CP-SAT time limit per solve, s (default 60)")
    t.add_argument("--solvers", metavar="LIST",
                   help="comma-separated subset of gpgp,gpgp-paper,auction,auction-paper")
    t.add_argument("--csv", default=None, metavar="PATH",
                   help="per-plan CSV (default bench/results/table1.csv)")
    t.add_argument("--out", default=None, metavar="MD",
                   help="markdown file whose table1 section is rewritten "
                        "(e.g. docs/BENCHMARKS.md; default: print only)")
    t.set_defaults(handler=cmd_table1)

    s = bsub.add_parser("scaling", help="planning time and memory against size",
                        description="Planning time and peak memory of gpgp, the auction and "
                                    "CP-SAT (within a time limit) for growing walls and teams; "
                                    "a plot of time against size.")
    s.add_argument("--sizes", default="10,20,50,100,200", metavar="LIST",
                   help="brick counts (default 10,20,50,100,200)")
    s.add_argument("--agents", default="3,4,6,10", metavar="LIST",
                   help="team sizes from 3,4,6,10 (default all)")
    s.add_argument("--solvers", metavar="LIST", help="subset of gpgp,gpgp-paper,auction,exact,cpsat-cold "
                        "(default: all but cpsat-cold, i.e. CP-SAT without warm start)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--criteria", default="0.5,0.35,0.15", metavar="A,B,G[;A,B,G]",
                   help="criteria, several separated by ';' (default 0.5,0.35,0.15)")
    s.add_argument("--exact-limit", type=float, default=60.0, metavar="S",
                   help="CP-SAT time limit per solve, s (default 60)")
    s.add_argument("--timeout", type=float, default=900.0, metavar="S",
                   help="kill a heuristic solve after this long (default 900)")
    s.add_argument("--no-python-memory", action="store_true",
                   help="skip the second, tracemalloc-instrumented solve")
    s.add_argument("--csv", default=None, metavar="PATH",
                   help="per-solve CSV (default bench/results/scaling.csv)")
    s.add_argument("--plot", default=None, metavar="PNG", help="default docs/scaling.png")
    s.add_argument("--out", default=None, metavar="MD",
                   help="markdown file whose scaling section is rewritten (default: print only)")
    s.set_defaults(handler=cmd_scaling)

    q = bsub.add_parser("sitl-load", help="the SITL mock's process CPU, idle and streaming",
                        description="Process CPU of the mock idle (no client, 1x) and with the "
                                    "team armed and streaming (10x), side by side.")
    q.add_argument("mission", nargs="?", default="configs/missions/paper_mission2.yaml")
    q.add_argument("--seconds", type=float, default=10.0, help="wall seconds per run")
    q.add_argument("--out", default=None, metavar="MD", help="e.g. docs/BENCHMARKS.md")
    q.set_defaults(handler=cmd_sitl_load)

    r = bsub.add_parser("separation", help="randomised-timing flights: wall, collisions, "
                        "separation, fidelity",
                        description="Seeded runs per mission in the SITL mock with the UGV "
                                    "arm cycle and the locate phase drawn from ranges.")
    r.add_argument("missions", nargs="*", default=["configs/missions/paper_mission2.yaml",
                                                   "configs/missions/mbzirc2020.yaml"])
    r.add_argument("--runs", type=int, default=20, help="runs per mission (default 20)")
    r.add_argument("--seed", type=int, default=1, help="seed of the first run (default 1)")
    r.add_argument("--speedup", type=float, default=10.0, help="mock speed-up (default 10)")
    r.add_argument("--arm", default="4,10", metavar="LO,HI", help="UGV arm cycle range, s")
    r.add_argument("--locate", default="3,8", metavar="LO,HI", help="locate range, s")
    r.add_argument("--csv", default=None, metavar="PATH",
                   help="per-run CSV (default bench/results/separation.csv)")
    r.add_argument("--out", default=None, metavar="MD", help="e.g. docs/BENCHMARKS.md")
    r.set_defaults(handler=cmd_separation)


def _ints(text: str, flag: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values:
        raise InputError([Problem(flag, f"expected comma-separated integers, got '{text}'")])
    return values


def _names(text: str | None) -> list[str] | None:
    return [x.strip() for x in text.split(",") if x.strip()] if text else None


def _criteria(text: str) -> list[tuple[float, float, float]]:
    from planner.cli import parse_criteria

    return [parse_criteria(part.strip()) for part in text.split(";") if part.strip()]


def _command() -> str:
    return "mortar " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def cmd_table1(args: argparse.Namespace) -> int:
    from bench import table1

    if args.missions < 1:
        raise InputError([Problem("--missions", f"must be at least 1, got {args.missions}")])
    try:
        return table1.main(seed=args.seed, count=args.missions, time_limit=args.time_limit,
                           csv_path=args.csv or table1.DEFAULT_CSV, out=args.out,
                           solvers=_names(args.solvers), command=_command())
    except ValueError as exc:
        raise InputError([Problem("--solvers", str(exc))]) from None


def cmd_scaling(args: argparse.Namespace) -> int:
    from bench import missions, scaling

    agents = _ints(args.agents, "--agents")
    bad = [a for a in agents if a not in missions.TEAMS]
    if bad:
        raise InputError([Problem("--agents", f"team sizes must be among "
                                              f"{sorted(missions.TEAMS)}, got {bad}")])
    sizes = _ints(args.sizes, "--sizes")
    if min(sizes) < 4:
        raise InputError([Problem("--sizes", "a wall needs at least 4 bricks (all colours)")])
    try:
        return scaling.main(sizes=sizes, agents=agents, solvers=_names(args.solvers),
                            seed=args.seed, criteria=_criteria(args.criteria),
                            exact_limit=args.exact_limit, heuristic_timeout=args.timeout,
                            python_memory=not args.no_python_memory,
                            csv_path=args.csv or scaling.DEFAULT_CSV,
                            plot_path=args.plot or scaling.DEFAULT_PLOT, out=args.out,
                            command=_command())
    except ValueError as exc:
        raise InputError([Problem("--solvers", str(exc))]) from None


def cmd_sitl_load(args: argparse.Namespace) -> int:
    from bench import sitl_load

    if not args.seconds > 0:
        raise InputError([Problem("--seconds", f"must be positive, got {args.seconds}")])
    return sitl_load.main(args.mission, args.seconds, args.out, _command())


def _range(text: str, flag: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(","))
    except ValueError:
        lo = hi = -1.0
    if not 0 <= lo <= hi:
        raise InputError([Problem(flag, f"expected LO,HI seconds with 0 <= LO <= HI, got '{text}'")])
    return lo, hi


def cmd_separation(args: argparse.Namespace) -> int:
    from bench import separation

    if args.runs < 1:
        raise InputError([Problem("--runs", f"must be at least 1, got {args.runs}")])
    if not args.speedup > 0:
        raise InputError([Problem("--speedup", f"must be positive, got {args.speedup}")])
    return separation.main(args.missions, args.runs, args.seed, args.speedup,
                           _range(args.arm, "--arm"), _range(args.locate, "--locate"),
                           args.csv or separation.DEFAULT_CSV, args.out, _command())
