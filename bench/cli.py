"""`mortar bench table1`, `scaling` and `faults`: the benchmark subcommands."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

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
    t.add_argument("--model", default="chain", choices=("chain", "zones", "both"),
                   help="domain model: the paper's chain (default; section 'table1'), the zone "
                        "model (section 'table1-zones', bench/results/table1-zones.csv) or both")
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
    s.add_argument("--model", default="chain", choices=("chain", "zones", "both"),
                   help="domain model: the paper's chain (default; section 'scaling'), the "
                        "zone model (section 'scaling-zones', bench/results/scaling-zones.csv) "
                        "or both")
    s.set_defaults(handler=cmd_scaling)

    g = bsub.add_parser("signing", help="MAVLink 2 signing: command outcomes and CPU cost",
                        description="Arm, take-off, mode and mission start against a signing "
                                    "mock from signed, unsigned, wrongly keyed and replaying "
                                    "clients; and the executive's CPU for 4 links at 20 Hz, "
                                    "signed against unsigned, in one run.")
    g.add_argument("--seconds", type=float, default=20.0, metavar="S",
                   help="wall seconds per CPU phase (default 20)")
    g.add_argument("--rounds", type=int, default=3, help="unsigned/signed phase pairs (default 3)")
    g.set_defaults(handler=lambda a: __import__("bench.signing").signing.run(a.seconds, a.rounds))

    f = bsub.add_parser("fuzz-files", help="malformed plan/agent/fault/mission files: clear "
                                           "errors?",
                        description="N seeded mutations of a valid file of every kind the "
                                    "field CLI reads, each put through what the CLI does with "
                                    "it; counts clear errors, still-valid files, unclear errors "
                                    "and crashes. Exit 1 if any crash or unclear error.")
    f.add_argument("-n", type=int, default=200, metavar="N", help="files per kind (default 200)")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--csv", default=None, metavar="PATH",
                   help="per-file CSV (default bench/results/fuzz_files.csv)")
    f.add_argument("--out", default=None, metavar="MD",
                   help="markdown file whose fuzz-files section is rewritten (default: print only)")
    f.set_defaults(handler=cmd_fuzz_files)

    d = bsub.add_parser("distributed", help="planning over Zenoh between processes; liveness",
                        description="Plan paper_mission2 in process and with 4 `mortar agent` "
                                    "processes over Zenoh on loopback (time, CPU, messages, "
                                    "bytes, same plan), and time how fast a peer notices an "
                                    "agent killed (kill -9) or frozen (SIGSTOP).")
    d.add_argument("--runs", type=int, default=5, help="planning runs per mode (default 5)")
    d.add_argument("--kills", type=int, default=10, help="liveness runs per signal (default 10)")
    d.add_argument("--flight", action="store_true",
                   help="instead: demo --distributed on paper_mission2 once, then --kills runs "
                        "with one UAV's agent killed at a random time")
    d.add_argument("--speedup", type=float, default=4.0, help="with --flight (default 4)")
    d.add_argument("--no-clean", action="store_true",
                   help="with --flight: only the kill runs (no run without a kill)")
    d.add_argument("--keep", action="store_true",
                   help="with --flight: keep the runs already in the CSV and fly --kills more, "
                        "seeded on from the last one kept")
    d.add_argument("--csv", default=None, metavar="PATH",
                   help="per-run CSV (default bench/results/distributed.csv)")
    d.add_argument("--out", default=None, metavar="MD",
                   help="markdown file whose distributed section is rewritten (default: print only)")
    d.set_defaults(handler=cmd_distributed)

    v = bsub.add_parser("view-load", help="setpoint-tick lateness with and without view clients",
                        description="One demo run in the SITL mock with the live web view on: "
                                    "setpoint-tick lateness with no client, then with N "
                                    "clients (Chromium pages or SSE readers) connected.")
    v.add_argument("mission", nargs="?", default=None, metavar="MISSION",
                   help="mission file (default paper_mission1)")
    v.add_argument("--speedup", type=float, default=5.0, help="default 5")
    v.add_argument("--clients", type=int, default=3, help="default 3")
    v.add_argument("--repeat", type=int, default=1, metavar="N",
                   help="runs, each with both phases (default 1)")
    v.add_argument("--clients-nice", type=int, default=0, metavar="N",
                   help="run the clients at this nice level (default 0: as the executive)")
    v.add_argument("--clients-kind", choices=("chromium", "sse"), default="chromium",
                   help="real Chromium pages (default) or plain server-sent-event readers")
    v.add_argument("--out", default=None, metavar="MD",
                   help="markdown file whose view section is rewritten (default: print only)")
    v.set_defaults(handler=cmd_view_load)

    r = bsub.add_parser("realism", help="the plan flown in the realistic SITL mock",
                        description="Fly the gpgp plan end to end in the SITL mock with "
                                    "realism on (missions x flavours x seeds): wall right, "
                                    "worst true slot error, settle times, executed/planned "
                                    "makespan; then release accuracy and completion against "
                                    "one realism parameter (the hover offset by default).")
    r.add_argument("--missions", default="paper_mission1,paper_mission2", metavar="LIST")
    r.add_argument("--flavours", default="px4,ardupilot", metavar="LIST")
    r.add_argument("--seeds", default="1,2,3,4,5,6,7,8,9,10", metavar="LIST")
    r.add_argument("--speedup", type=float, default=10.0, help="default 10")
    r.add_argument("--sweep", default="hover_offset_m", metavar="PARAM",
                   help="Realism parameter to sweep (default hover_offset_m)")
    r.add_argument("--values", default="0,0.02,0.04,0.06,0.08,0.12,0.16", metavar="LIST",
                   help="its values ('' = no sweep)")
    r.add_argument("--sweep-seeds", default="1,2", metavar="LIST")
    r.add_argument("--sweep-mission", default="paper_mission1", metavar="NAME")
    r.add_argument("--sweep-flavour", default="px4", choices=("px4", "ardupilot"))
    r.add_argument("--csv", default=None, metavar="PATH",
                   help="per-run CSV (default bench/results/realism.csv)")
    r.add_argument("--out", default=None, metavar="MD",
                   help="markdown file whose realism section is rewritten (default: print)")
    r.add_argument("--section", default="realism", metavar="NAME",
                   help="name of the marked section to rewrite (default realism)")
    r.set_defaults(handler=cmd_realism)

    f = bsub.add_parser("faults", help="fault campaigns in the SITL mock with recovery on",
                        description="Seeded runs in the mock on paper_mission1 and "
                                    "paper_mission2 per fault kind (grasp p=0.2, one drop in "
                                    "transit with spares, a UAV dying, the UGV dying, 20 %% "
                                    "packet loss, a 3 s outage, a mixture): complete walls, "
                                    "slots built against a perfect re-planner, makespan "
                                    "overhead, re-plans and re-planning time.")
    f.add_argument("--runs", type=int, default=10, metavar="N", help="runs per kind (default 10)")
    f.add_argument("--speedup", type=float, default=20.0, help="simulation speed-up (default 20)")
    f.add_argument("--kinds", metavar="LIST", help="subset of grasp,drop,uav_death,ugv_death,"
                                                   "loss,outage,mixture")
    f.add_argument("--missions", metavar="LIST", help="subset of paper_mission1,paper_mission2")
    f.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    f.add_argument("--keep", metavar="DIR", help="keep every run's directory here")
    f.add_argument("--out", default=None, metavar="MD",
                   help="markdown file whose faults section is rewritten (default: print only)")
    f.add_argument("--csv", metavar="PATH",
                   help="per-run CSV, appended as runs end (default bench/results/faults.csv)")
    f.add_argument("--render", metavar="CSV,...",
                   help="no runs: rebuild the table from these stored CSVs (a campaign split "
                        "over several processes)")
    f.set_defaults(handler=cmd_faults)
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
    r.add_argument("--model", choices=("chain", "zones"), default="zones",
                   help="planning model (default zones)")
    r.add_argument("--faults", default=None, metavar="FILE",
                   help="mock fault settings (as `mortar sitl --faults`), e.g. a "
                        "battery_drain_x below 1 for a longer endurance")
    r.add_argument("--plan", default=None, metavar="FILE",
                   help="fly this plan file (one mission only) instead of planning with gpgp, "
                        "e.g. the exact solver's")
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
                           csv_path=args.csv or (None if args.model == "zones"
                                                 else table1.DEFAULT_CSV), out=args.out,
                           solvers=_names(args.solvers), command=_command(), model=args.model)
    except ValueError as exc:
        raise InputError([Problem("--solvers", str(exc))]) from None


def cmd_faults(args: argparse.Namespace) -> int:
    from bench import faults

    if args.runs < 1:
        raise InputError([Problem("--runs", f"must be at least 1, got {args.runs}")])
    kinds = _names(args.kinds)
    bad = [k for k in kinds or () if k not in faults.KINDS]
    if bad:
        raise InputError([Problem("--kinds", f"unknown fault kind(s) {', '.join(bad)} "
                                             f"(expected {', '.join(faults.KINDS)})")])
    missing = [f for f in _names(args.render) or () if not Path(f).is_file()]
    if missing:
        raise InputError([Problem("--render", f"no such CSV file: {f}") for f in missing])
    return faults.main(runs=args.runs, speedup=args.speedup, kinds=kinds,
                       missions=_names(args.missions), out=args.out, seed=args.seed,
                       keep=args.keep, command=_command(), csv_path=args.csv,
                       render_from=_names(args.render))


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
                            csv_path=args.csv or (None if args.model == "zones"
                                                 else scaling.DEFAULT_CSV),
                            plot_path=args.plot or (None if args.model == "zones"
                                                    else scaling.DEFAULT_PLOT),
                            out=args.out, command=_command(), model=args.model)
    except ValueError as exc:
        raise InputError([Problem("--solvers", str(exc))]) from None


def cmd_fuzz_files(args: argparse.Namespace) -> int:
    from pathlib import Path

    from bench import fuzz_files

    if args.n < 1:
        raise InputError([Problem("-n", f"must be at least 1, got {args.n}")])
    return fuzz_files.main(n=args.n, seed=args.seed,
                           csv_path=Path(args.csv) if args.csv else fuzz_files.DEFAULT_CSV,
                           out=args.out, command=_command())


def cmd_distributed(args: argparse.Namespace) -> int:
    from bench import distributed

    for flag, value in (("--runs", args.runs), ("--kills", args.kills)):
        if value < 1:
            raise InputError([Problem(flag, f"must be at least 1, got {value}")])
    if args.flight:
        return distributed.main_flights(args.kills, args.speedup, args.csv or
                                        distributed.FLIGHT_CSV, args.out, _command(),
                                        clean=not args.no_clean, keep=args.keep)
    return distributed.main(runs=args.runs, kills=args.kills,
                            csv_path=args.csv or distributed.DEFAULT_CSV, out=args.out,
                            command=_command())


def cmd_view_load(args: argparse.Namespace) -> int:
    from bench import view_load

    if args.clients < 1 or args.repeat < 1 or not args.speedup > 0:
        raise InputError([Problem("--clients/--repeat/--speedup", "need at least 1 client, "
                                                                  "1 run and a positive "
                                                                  "speed-up")])
    return view_load.main(args.mission, args.speedup, args.clients, args.clients_kind,
                          args.out, _command(), args.repeat, args.clients_nice)
def _floats(text: str, flag: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise InputError([Problem(flag, f"expected comma-separated numbers, got '{text}'")]) \
            from None


def cmd_realism(args: argparse.Namespace) -> int:
    from dataclasses import fields
    from pathlib import Path

    from bench import realism
    from sitl_mock.realism import Realism

    known = {f.name for f in fields(Realism)}
    if args.sweep not in known:
        raise InputError([Problem("--sweep", f"unknown realism parameter '{args.sweep}' "
                                             f"(one of {', '.join(sorted(known))})")])
    flavours = _names(args.flavours) or []
    bad = [f for f in flavours if f not in ("px4", "ardupilot")]
    if bad:
        raise InputError([Problem("--flavours", f"unknown flavour(s) {bad}")])
    missions = _names(args.missions) or []
    for m in missions + [args.sweep_mission]:
        path = realism._mission_path(m)
        if not path.exists():
            raise InputError([Problem("--missions", f"no mission '{m}' ({path} not found)")])
    return realism.main(missions, flavours, _ints(args.seeds, "--seeds"), args.speedup,
                        args.sweep, _floats(args.values, "--values"),
                        _ints(args.sweep_seeds, "--sweep-seeds"), args.sweep_mission,
                        args.sweep_flavour, Path(args.csv or realism.DEFAULT_CSV),
                        realism.sweep_csv_of(Path(args.csv or realism.DEFAULT_CSV)),
                        args.out, _command(),
                        section=args.section)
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


def _faults(path: str | None):
    if not path:
        return None
    from sitl_mock.faults import Faults
    return Faults.from_yaml(path)


def cmd_separation(args: argparse.Namespace) -> int:
    from bench import separation

    if args.runs < 1:
        raise InputError([Problem("--runs", f"must be at least 1, got {args.runs}")])
    if not args.speedup > 0:
        raise InputError([Problem("--speedup", f"must be positive, got {args.speedup}")])
    if args.plan is not None and len(args.missions) != 1:
        raise InputError([Problem("--plan", "needs exactly one mission (the plan's), got "
                                  f"{len(args.missions)}")])
    return separation.main(args.missions, args.runs, args.seed, args.speedup,
                           _range(args.arm, "--arm"), _range(args.locate, "--locate"),
                           args.csv or separation.DEFAULT_CSV, args.out, _command(),
                           args.model, _faults(args.faults), args.plan)
