"""`mortar bench distributed`: planning over Zenoh between processes against in process,
and how fast the survivors notice a peer that dies (kill -9) or freezes (SIGSTOP).

Planning: paper_mission2 (4 agents) planned R times in process (`mortar plan`'s engine;
once more with `wire=True` for the JSON bytes) and R times by 4 `mortar agent --plan-only`
processes on loopback.  Per run: planning time (first agent's start to last agent's
finish, after the team assembled), the processes' CPU time during planning (os.times),
messages and bytes, and whether the assembled plan equals the in-process one.

Liveness: a `mortar agent` waits for its team with its token up; a monitor session in
this process connected to it records when the token's DELETE arrives after `kill -9`
(TCP reset) and after SIGSTOP (only the transport lease can tell), over K runs each.

Flight (`--flight`): `mortar demo paper_mission2 --distributed` once (wall, each robot
process's CPU from os.wait4), then K runs with one UAV's agent killed (SIGKILL) at a
seeded random time: detection, re-planning time, and what the survivors built against the
most their re-plan could still build.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

from bench import report
from mortar.paths import ROOT

MISSION = ROOT / "configs" / "missions" / "paper_mission2.yaml"
WAITER_MISSION = ROOT / "configs" / "missions" / "paper_mission1.yaml"
AGENTS = ROOT / "configs" / "agents"
DEFAULT_CSV = report.RESULTS / "distributed.csv"
FLIGHT_CSV = report.RESULTS / "distributed_flight.csv"


@dataclass(frozen=True)
class PlanRow:
    mode: str                 # "in-process" | "zenoh"
    run: int
    planning_s: float
    wall_s: float             # zenoh: spawning the processes to the last exit
    cpu_s: float              # process CPU time while planning (sum over processes)
    messages: int             # protocol messages (a broadcast is one)
    sent: int                 # everything published, with retries, answers and Finished
    bytes: int                # JSON bytes of the messages sent (zenoh: whole envelopes)
    received_bytes: int       # zenoh: bytes that arrived at the agents, summed
    retries: int
    same_plan: bool


@dataclass(frozen=True)
class LiveRow:
    signal: str
    run: int
    detect_s: float


def _mortar(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mortar", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _comparable(plan: dict) -> tuple:
    m = plan["metrics"]
    return (plan["agents"], plan["bricks"],
            tuple(m[k] for k in ("quality", "makespan_s", "cost", "objective")))


def in_process(runs: int) -> tuple[list[PlanRow], tuple]:
    import os

    from planner.mission import load_mission
    from planner.plan import plan_to_dict
    from planner.problem import derive_problem
    from planner.solvers import SolveOptions, plan_mission

    mission = load_mission(MISSION)
    problem = derive_problem(mission)
    _plan, wired = plan_mission(mission, "gpgp", SolveOptions(params={"wire": True}), problem)
    rows, reference = [], None
    for k in range(runs):
        t = os.times()
        plan, result = plan_mission(mission, "gpgp", SolveOptions(), problem)
        u = os.times()
        key = _comparable(plan_to_dict(plan))
        reference = reference or key
        rows.append(PlanRow("in-process", k, plan.metrics.planning_time_s, math.nan,
                            u.user + u.system - t.user - t.system, result.info["messages"],
                            result.info["messages"], wired.info["bytes"], 0, 0,
                            key == reference))
    return rows, reference


def over_zenoh(runs: int, reference: tuple) -> list[PlanRow]:
    from transport.zenoh_transport import unused_tcp_port

    team = ("uav1", "uav2", "uav3", "ugv1")
    rows = []
    for k in range(runs):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp)
            ports = [unused_tcp_port() for _ in team]
            started = time.monotonic()
            procs = []
            for i, a in enumerate(team):
                args = ["agent", str(MISSION), "--agent", str(AGENTS / f"{a}.yaml"),
                        "--plan-only", "-o", str(out), "--listen", f"tcp/127.0.0.1:{ports[i]}"]
                for p in ports[:i]:
                    args += ["--connect", f"tcp/127.0.0.1:{p}"]
                procs.append(_mortar(*args))
            codes = [p.wait(timeout=120) for p in procs]
            wall = time.monotonic() - started
            if any(codes):
                errors = "; ".join(p.stderr.read().strip() for p in procs)
                raise RuntimeError(f"zenoh planning run {k} failed: {errors}")
            files = [json.loads((out / f"{a}.json").read_text()) for a in team]
            done = subprocess.run([sys.executable, "-m", "mortar", "plan-assemble", str(MISSION),
                                   str(out), "-o", str(out / "plan.json")], cwd=ROOT,
                                  capture_output=True, text=True)
            same = done.returncode == 0 and \
                _comparable(json.loads((out / "plan.json").read_text())) == reference
        t = [f["transport"] for f in files]
        sent = sum(x["sent"] for x in t)
        extra = sum(x["retries"] + x["answers"] for x in t) + len(team)   # + one Finished each
        rows.append(PlanRow(
            "zenoh", k,
            max(f["timing"]["finished_unix"] for f in files)
            - min(f["timing"]["started_unix"] for f in files),
            wall, sum(f["timing"]["cpu_s"] for f in files), sent - extra, sent,
            sum(x["bytes_sent"] for x in t), sum(x["bytes_received"] for x in t),
            sum(x["retries"] for x in t), same))
    return rows


def liveness(runs: int) -> list[LiveRow]:
    from transport.liveness import Liveness
    from transport.zenoh_transport import ZenohSettings, open_session, unused_tcp_port

    rows = []
    for sig_name, sig in (("SIGKILL", signal.SIGKILL), ("SIGSTOP", signal.SIGSTOP)):
        for k in range(runs):
            port = unused_tcp_port()
            with tempfile.TemporaryDirectory() as tmp:
                proc = _mortar("agent", str(WAITER_MISSION), "--agent",
                               str(AGENTS / "uav1.yaml"), "--plan-only", "-o", tmp,
                               "--join-s", "60", "--listen", f"tcp/127.0.0.1:{port}")
                session = open_session(ZenohSettings(connect=(f"tcp/127.0.0.1:{port}",)))
                live = Liveness(session, "paper_mission1", None, "bench")
                try:
                    if not _wait(live, "join", 0, 30):
                        raise RuntimeError("the waiting agent's token never appeared")
                    n = len(live.events())
                    sent = time.monotonic()
                    proc.send_signal(sig)
                    left = _wait(live, "leave", n, 15)
                    rows.append(LiveRow(sig_name, k, left.mono_time - sent if left else math.nan))
                finally:
                    if sig == signal.SIGSTOP:
                        proc.send_signal(signal.SIGCONT)
                    proc.kill()
                    proc.wait()
                    live.close()
                    session.close()
    return rows


def _wait(live, kind: str, start: int, timeout: float):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for e in live.events(start):
            if e.kind == kind and e.agent == "uav1":
                return e
        time.sleep(0.002)
    return None


def _stat(values) -> str:
    xs = [v for v in values if v == v]
    if not xs:
        return "–"
    return f"{report.median(xs):.3f} (min {min(xs):.3f}, max {max(xs):.3f})"


def render(local: list[PlanRow], remote: list[PlanRow], live: list[LiveRow],
           command: str) -> str:
    med = lambda rows, f: report.median(getattr(r, f) for r in rows)  # noqa: E731
    lines = [
        "## Distributed planning and liveness (Zenoh, one process per robot)",
        "",
        f"Measured {time.strftime('%Y-%m-%d')} with `{command}` on {report.machine()} "
        "(shared with other jobs; timings ±30 %). Zenoh "
        f"{_zenoh_version()}, peers on tcp/127.0.0.1, multicast scouting off, "
        "transport lease 1 s.",
        "",
        f"**Planning paper_mission2** (20 bricks, 3 UAVs + UGV), medians of {len(local)} "
        f"in-process and {len(remote)} Zenoh runs:",
        "",
        "| | in process (1 process) | over Zenoh (4 processes) |",
        "|---|---|---|",
        f"| planning time | {med(local, 'planning_s') * 1000:.0f} ms | "
        f"{med(remote, 'planning_s') * 1000:.0f} ms |",
        f"| CPU time while planning (all processes) | {med(local, 'cpu_s') * 1000:.0f} ms | "
        f"{med(remote, 'cpu_s') * 1000:.0f} ms |",
        f"| start of the processes to the last exit | – | {med(remote, 'wall_s'):.2f} s |",
        f"| protocol messages (a broadcast is one) | {med(local, 'messages'):.0f} | "
        f"{med(remote, 'messages'):.0f} |",
        f"| published, with retries, answers and `Finished` | {med(local, 'sent'):.0f} | "
        f"{med(remote, 'sent'):.0f} |",
        f"| JSON bytes sent (Zenoh: whole envelopes) | {med(local, 'bytes'):.0f} | "
        f"{med(remote, 'bytes'):.0f} |",
        f"| bytes that arrived, summed over agents | – | {med(remote, 'received_bytes'):.0f} |",
        f"| retries | 0 | {sum(r.retries for r in remote)} in all runs |",
        f"| plan equal to the in-process plan | {sum(r.same_plan for r in local)}/{len(local)} | "
        f"{sum(r.same_plan for r in remote)}/{len(remote)} |",
        "",
        f"**Liveliness** (`mortar/<mission>/alive/<agent>/<session>`), time from the signal to "
        f"the DELETE at a peer, median (min, max) of {len(live) // 2} runs each:",
        "",
        "| what happened to the agent's process | detected after (s) |",
        "|---|---|",
        f"| `kill -9` (TCP connection reset) | {_stat(r.detect_s for r in live if r.signal == 'SIGKILL')} |",
        f"| SIGSTOP (frozen: connection open, silent) | {_stat(r.detect_s for r in live if r.signal == 'SIGSTOP')} |",
        f"| not detected | {sum(1 for r in live if r.detect_s != r.detect_s)} |",
    ]
    return "\n".join(lines)


def _zenoh_version() -> str:
    try:
        from importlib.metadata import version
        return version("eclipse-zenoh")
    except Exception:  # noqa: BLE001
        return "?"


def main(runs: int, kills: int, csv_path: str | Path, out: str | None, command: str) -> int:
    local, reference = in_process(runs)
    remote = over_zenoh(runs, reference)
    live = liveness(kills)
    report.write_csv(local + remote, csv_path)
    report.write_csv(live, Path(csv_path).with_name(Path(csv_path).stem + "_liveness.csv"))
    body = render(local, remote, live, command)
    print(body)
    if out:
        report.update_section("distributed", body, out)
        print(f"rewrote the distributed section of {out}", file=sys.stderr)
    bad = [r for r in local + remote if not r.same_plan]
    return 1 if bad else 0


# ---------------------------------------------------------------- flying, one process each
@dataclass(frozen=True)
class FlightRow:
    run: int                  # -1: the clean run (nobody killed)
    seed: int
    killed: str               # agent killed ("" for the clean run)
    kill_at_s: float          # wall s after the common start
    exit: int                 # the demo's exit code (0 right, 3 best allowed, 1 failed)
    wall_ok: bool             # every built slot right (and complete for the clean run)
    placed: int               # bricks on the wall at the end (world report)
    most: int                 # placed at the re-plan + what the re-plan still planned
    slots: int
    detect_s: float           # kill to the survivors' DELETE (worst survivor)
    replan_s: float           # DELETE to the new plan in hand (drain + agree + plan), worst
    planning_s: float         # the GPGP re-coordination itself, worst survivor
    survivors: int
    extra: int                # bricks resting outside a slot (placed twice or astray)
    cpu_s: str                # per process: agent=CPU s
    wall_s: float             # the demo, start to end


def _flight(run: int, seed: int, speedup: float, kill: tuple[str, float] | None,
            workdir: Path) -> FlightRow:
    from executive.demo import wall_verdict
    from executive.distributed_demo import run_demo_distributed
    from sitl_mock.realism import Realism

    lines: list[str] = []
    out = workdir / f"run{run}"
    started = time.monotonic()
    code = run_demo_distributed(str(FLIGHT_MISSION), out, speedup, None, False, lines.append,
                                Realism(), None, kill)
    wall = time.monotonic() - started
    summary_path = out / "summary.json"
    if not summary_path.exists():
        raise RuntimeError(f"flight run {run} wrote no summary: " + " | ".join(lines[-8:]))
    s = json.loads(summary_path.read_text())
    world = s.get("wall") or {}
    slots = world.get("slots", [])
    placed = sum(1 for x in slots if x.get("placed"))
    procs = s.get("processes", {})
    detect = replan = planning = math.nan
    survivors = len(procs)
    most = len(slots)
    if kill is not None:
        killed_unix = procs.get(kill[0], {}).get("killed_unix")
        seen, plans, totals = [], [], []
        for a, p in procs.items():
            if a == kill[0]:
                continue
            for lost in p.get("lost_seen", []):
                if lost["agent"] == kill[0] and killed_unix:
                    seen.append(lost["seen_unix"] - killed_unix)
            res = json.loads((out / "agents" / a / "result.json").read_text()) \
                if (out / "agents" / a / "result.json").exists() else {}
            for t in res.get("replan_timings", []):
                if "planned_unix" in t:
                    totals.append(t["planned_unix"] - t["seen_unix"])
                    plans.append(t.get("planning_s", math.nan))
        detect = max(seen) if seen else math.nan
        replan = max(totals) if totals else math.nan
        planning = max(plans) if plans else math.nan
        survivors = len(procs) - 1
        rp = (s.get("replans") or [])
        if rp:
            most = rp[-1]["placed"] + rp[-1]["to_build"]
    complete, right = wall_verdict(_Wall(world))
    return FlightRow(run, seed, kill[0] if kill else "", kill[1] if kill else math.nan, code,
                     complete if kill is None else right, placed, most, len(slots), detect,
                     replan, planning, survivors, len(world.get("extra", [])),
                     " ".join(f"{a}={p['cpu_s']:.1f}" for a, p in sorted(procs.items())), wall)


class _Wall:
    def __init__(self, wall):
        self.wall = wall


FLIGHT_MISSION = ROOT / "configs" / "missions" / "paper_mission2.yaml"


def flights(kill_runs: int, speedup: float, seed0: int = 1, each=lambda rows: None,
            clean: bool = True) -> list[FlightRow]:
    """The clean run, then the kill runs; `each(rows)` after every run (partial results
    are kept if the campaign is stopped)."""
    import random

    from planner.mission import load_mission
    from planner.solvers import SolveOptions, plan_mission

    mission = load_mission(FLIGHT_MISSION)
    plan, _ = plan_mission(mission, "gpgp", SolveOptions())
    flight_wall = plan.metrics.makespan_s / speedup
    uavs = sorted(a.id for a in mission.agents if a.type == "uav")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        if clean:
            rows.append(_flight(-1, 0, speedup, None, Path(tmp)))
            print(f"clean run: exit {rows[-1].exit}", file=sys.stderr)
            each(rows)
        for k in range(kill_runs):
            rng = random.Random(seed0 + k)
            victim = rng.choice(uavs)
            at = round(rng.uniform(0.1, 0.8) * flight_wall, 1)
            try:
                rows.append(_flight(k, seed0 + k, speedup, (victim, at), Path(tmp)))
            except Exception as exc:  # noqa: BLE001 - a broken run is a row, not the end
                print(f"kill run {k} broke: {exc}", file=sys.stderr)
                rows.append(FlightRow(k, seed0 + k, victim, at, -1, False, 0, 0, 0, math.nan,
                                      math.nan, math.nan, 0, 0, f"broke: {exc}"[:80], 0.0))
            print(f"kill run {k}: {victim} at {at} s: exit {rows[-1].exit}", file=sys.stderr)
            each(rows)
    return rows


def render_flights(rows: list[FlightRow], speedup: float, command: str) -> str:
    clean = [r for r in rows if r.run < 0]
    kills = [r for r in rows if r.run >= 0]
    lines = [
        "## Distributed flight (one `mortar agent` process per robot, Board over Zenoh)",
        "",
        f"Measured {time.strftime('%Y-%m-%d')} with `{command}` on {report.machine()} "
        f"(shared with other jobs). `mortar demo configs/missions/paper_mission2.yaml "
        f"--distributed` at {speedup:g}x: the SITL mock in the bench's process, one agent "
        "process per robot on loopback (Zenoh lease 3 s); CPU is each child's resource "
        "usage from its start to its exit (os.wait4), planning, preflight and flight.",
        "",
        "| run | exit | wall | bricks placed | CPU s per process | wall s |",
        "|---|---|---|---|---|---|",
    ]
    for r in clean:
        lines.append(f"| nobody killed | {r.exit} | {'right' if r.wall_ok else 'NOT right'} | "
                     f"{r.placed}/{r.slots} | {r.cpu_s} | {r.wall_s:.0f} |")
    if kills:
        lines += [
            "",
            f"**One UAV's agent killed (SIGKILL) at a random time**, {len(kills)} seeded runs "
            "(seed k: the UAV and the time, uniform over 10–80 % of the planned flight): "
            "detection = kill to the survivors' liveliness DELETE (worst survivor); "
            "re-plan = DELETE to the new plan in hand (finishing the current action, the "
            "halt agreement and the GPGP re-coordination); most = placed at the re-plan + "
            "what the survivors' new plan still builds (restrict() drops what needs the lost "
            "UAV, e.g. an orange brick, and what rests on it).",
            "",
            "| seed | killed at | exit | detection s | re-plan s (GPGP s) | built / most / "
            "slots | wall right as built | extra bricks | CPU s per process |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in kills:
            lines.append(
                f"| {r.seed} | {r.killed} {r.kill_at_s:.1f} s | {r.exit} | {report.num(r.detect_s)}"
                f" | {report.num(r.replan_s, 2)} ({report.num(r.planning_s, 2)}) | "
                f"{r.placed} / {r.most} / {r.slots} | {'yes' if r.wall_ok else 'NO'} | "
                f"{r.extra} | {r.cpu_s} |")
        det = [r.detect_s for r in kills if r.detect_s == r.detect_s]
        rep = [r.replan_s for r in kills if r.replan_s == r.replan_s]
        lines += [
            "",
            f"Detection median {_stat(det)} s over {len(det)} runs; re-plan median "
            f"{_stat(rep)} s; survivors built what their plan allowed (built = most) in "
            f"{sum(1 for r in kills if r.placed >= r.most)}/{len(kills)} runs; runs that did "
            f"not re-plan: {sum(1 for r in kills if r.replan_s != r.replan_s)}.",
        ]
    return "\n".join(lines)


def _renumbered(rows: list[FlightRow], base: int) -> list[FlightRow]:
    """Kill runs numbered on after `base` kept rows (the clean run keeps -1)."""
    return [r if r.run < 0 else replace(r, run=r.run + base) for r in rows]


def main_flights(kill_runs: int, speedup: float, csv_path: str | Path, out: str | None,
                 command: str, clean: bool = True, keep: bool = False) -> int:
    def save(rows: list[FlightRow]) -> str:
        report.write_csv(rows, csv_path)
        body = render_flights(rows, speedup, command)
        if out:
            report.update_section("distributed-flight", body, out)
        return body

    kept = report.read_csv_rows(FlightRow, csv_path) if keep else []
    first = max([r.seed for r in kept if r.run >= 0], default=0) + 1
    if keep:
        print(f"kept {len(kept)} run(s) from {csv_path}; kill runs go on from seed {first}",
              file=sys.stderr)
    rows = kept + flights(kill_runs, speedup, seed0=first, clean=clean,
                          each=lambda new: save(kept + _renumbered(new, len(kept))))
    rows = kept + _renumbered(rows[len(kept):], len(kept))
    print(save(rows))
    if out:
        print(f"rewrote the distributed-flight section of {out}", file=sys.stderr)
    return 0 if all(r.wall_ok for r in rows) else 1
