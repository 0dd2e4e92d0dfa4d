"""`mortar demo [MISSION] --distributed`: the SITL mock in this process and one `mortar
agent` process per robot on loopback (each plans with its peers over Zenoh, then flies
its own schedule); their logs are gathered into one execution log and one summary and the
wall is checked as `mortar demo` does, with the same output and exit codes.

Each robot process's CPU time is measured from outside (os.wait4's resource usage of the
child, everything from its start to its exit) and reported.  `kill=(agent, wall_s)` sends
SIGKILL to that agent's process `wall_s` after the common start (benchmarks, tests).
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

from executive.executor import Outcome
from executive.log import Record, read_log
from executive.mission_run import RunResult, write_outputs
from executive.summary import summarise

EXIT_GRACE_S = 120.0         # wall s beyond 3x the planned flight for the agents to finish
# a loaded 2-core machine stalls a niced process for over a second now and then: on
# loopback a killed process is seen at once anyway (its TCP connections reset), and a
# frozen one within this lease, the <= 3 s bound
DEMO_LEASE_MS = 3000
START_LIMIT_S = 300.0        # wall s for the agents to plan and pass the start barrier


@dataclass
class Child:
    agent: str
    proc: subprocess.Popen
    code: int | None = None
    user_s: float = 0.0
    system_s: float = 0.0
    wall_s: float = 0.0
    killed_unix: float | None = None

    @property
    def cpu_s(self) -> float:
        return self.user_s + self.system_s


def agent_command(mission_path: str, cfg_path: str, url: str, rate: float, out: Path,
                  mission_id: str, listen: str, connect: list[str], flavour: str | None,
                  quiet: bool) -> list[str]:
    cmd = [sys.executable, "-m", "mortar", "agent", mission_path, "--agent", cfg_path,
           "--url", url, "--clock-rate", f"{rate:g}", "-o", str(out), "--mission-id",
           mission_id, "--listen", listen, "--lease-ms", str(DEMO_LEASE_MS)]
    for c in connect:
        cmd += ["--connect", c]
    if flavour:
        cmd += ["--flavour", flavour]
    if quiet:
        cmd.append("--quiet")
    return cmd


def _relay(child: Child, say, lines: list[str]) -> None:
    for line in child.proc.stdout:
        line = line.rstrip("\n")
        lines.append(line)
        say(line)


def run_distributed(mission, mission_path: str, out_dir: Path, speedup: float = 5.0,
                    flavour: str | None = None, faults=None, realism=None,
                    progress: bool = True, say: Callable[[str], None] = print,
                    kill: tuple[str, float] | None = None) -> tuple[RunResult, list[Child]]:
    from sitl_mock import Simulation
    from transport.zenoh_transport import unused_tcp_port

    agents_dir = out_dir / "agents"
    shutil.rmtree(agents_dir, ignore_errors=True)      # this demo's own files of a last run
    agents_dir.mkdir(parents=True)
    sim = Simulation.from_mission(mission, speedup=speedup, flavour=flavour, faults=faults,
                                  ports={a.id: 0 for a in mission.agents}, realism=realism)
    team = sorted(a.id for a in mission.agents)
    cfgs = {a.id: a for a in mission.agents}
    mission_id = f"demo-{secrets.token_hex(4)}"
    ports = {a: unused_tcp_port() for a in team}
    children: dict[str, Child] = {}
    stderr: dict[str, str] = {}
    with sim:
        urls = {c.agent: f"udpout://{c.host}:{c.port}" for c in sim.connections()}
        say(f"starting {len(team)} agent processes (Zenoh on loopback, mission id "
            f"{mission_id})")
        for k, a in enumerate(team):
            cmd = agent_command(str(Path(mission_path).resolve()), str(cfgs[a].path), urls[a],
                                speedup, agents_dir, mission_id, f"tcp/127.0.0.1:{ports[a]}",
                                [f"tcp/127.0.0.1:{ports[b]}" for b in team[:k]], flavour,
                                not progress)
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True, bufsize=1)
            children[a] = Child(a, proc)
        started = time.monotonic()
        threads = []
        for c in children.values():
            th = threading.Thread(target=_relay, args=(c, say, []), daemon=True)
            th.start()
            threads.append(th)
            e = threading.Thread(target=lambda c=c: stderr.__setitem__(
                c.agent, c.proc.stderr.read()), daemon=True)
            e.start()
            threads.append(e)
        _wait_all(children, started, agents_dir, kill, mission)
        for th in threads:
            th.join(5)
        wall = sim.world_report().to_dict()
    for a, text in sorted(stderr.items()):
        for line in text.strip().splitlines():
            say(f"{a} stderr: {line}")
    return gather(mission, agents_dir, children, wall, out_dir), list(children.values())


def _wait_all(children: dict[str, Child], started: float, agents_dir: Path, kill, mission
              ) -> None:
    """Reap every child (its exit code and resource usage); SIGKILL `kill`'s agent on time;
    kill whoever is still running long after the planned flight should have ended."""
    limit = time.monotonic() + START_LIMIT_S
    start = None
    while any(c.code is None for c in children.values()):
        for c in children.values():
            if c.code is not None:
                continue
            pid, status, usage = os.wait4(c.proc.pid, os.WNOHANG)
            if pid:
                c.code = os.waitstatus_to_exitcode(status)
                c.user_s, c.system_s = usage.ru_utime, usage.ru_stime
                c.wall_s = time.monotonic() - started
                c.proc.returncode = c.code
        if start is None and (start := _common_start(agents_dir)) is not None:
            limit = time.monotonic() + EXIT_GRACE_S + 3 * start["makespan_s"] / start["rate"]
        if kill is not None and start is not None:
            c = children.get(kill[0])
            if c is not None and c.code is None and c.killed_unix is None \
                    and time.time() >= start["start_unix"] + kill[1]:
                c.killed_unix = time.time()
                os.kill(c.proc.pid, signal.SIGKILL)
        if time.monotonic() > limit:
            for c in children.values():
                if c.code is None:
                    c.proc.kill()
            limit = time.monotonic() + 10.0
        time.sleep(0.05)


def _common_start(agents_dir: Path) -> dict | None:
    """The start.json an agent writes once the team passed the start barrier."""
    for path in sorted(agents_dir.glob("*/start.json")):
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
    return None


def gather(mission, agents_dir: Path, children: dict[str, Child], wall: dict,
           out_dir: Path) -> RunResult:
    """One plan, one execution log, one outcome and summary from the agents' files."""
    from planner.check import check_plan
    from planner.fields import InputError
    from planner.gpgp.assemble import assemble_plan, read_schedules
    from planner.plan import write_plan

    results = {}
    for a in children:
        path = agents_dir / a / "result.json"
        if path.exists():
            results[a] = json.loads(path.read_text(encoding="utf-8"))
    try:
        plan = assemble_plan(mission, read_schedules(agents_dir))
    except InputError as exc:
        why = "; ".join(str(p) for p in exc.problems)
        return RunResult(False, refused=f"the agents did not plan: {why}")
    problems = check_plan(mission, plan)
    if problems:
        return RunResult(False, refused=f"the agents' plan violates the model: {problems[0]}")
    write_plan(plan, out_dir / "plan.json")
    refused = [f"{a}: {r['refused']}" for a, r in sorted(results.items()) if r.get("refused")]
    if refused:
        return RunResult(False, refused="; ".join(refused))
    start = next((r["start_clock"] for r in results.values() if "start_clock" in r), None)
    records: list[Record] = []
    for a in children:
        log = agents_dir / a / "execution.jsonl"
        if not log.exists():
            continue
        r = results.get(a)
        shift = (r["t0_clock"] - start) if r and start is not None and "t0_clock" in r else 0.0
        records += [replace(x, t=x.t + shift) for x in read_log(log)]
    records.sort(key=lambda x: x.t)
    merged = out_dir / "execution.jsonl"
    merged.write_text("".join(x.to_json() + "\n" for x in records), encoding="utf-8")
    # robots the survivors took out of the team (and re-planned without)
    out = {k: v for r in results.values() for k, v in (r.get("out") or {}).items()}
    failures = []
    for a, c in sorted(children.items()):
        r = results.get(a)
        if a in out:
            continue                       # lost or failed, and the survivors carried on
        if r is None or "ok" not in r or (c.code not in (0, 1, 2) and not r.get("failure")):
            failures.append((0, a, f"{a}: its process ended with exit {c.code} and no result "
                                   f"(killed or crashed)"))
        elif r.get("failure"):
            failures.append((0 if r.get("failed_agent") == a else 1, a, r["failure"]))
    failures.sort()
    versions, replans = _versions(plan, agents_dir, results)
    up = [r for a, r in results.items() if a not in out]
    outcome = Outcome(
        ok=not failures and bool(up) and all(r.get("ok") for r in up),
        failure=failures[0][2] if failures else "",
        failed_agent=failures[0][1] if failures else "",
        safe_state=[line for a in sorted(results) for line in results[a].get("safe_state", [])],
        duration_s=max((x.t for x in records), default=0.0),
        cpu_s=sum(c.cpu_s for c in children.values()),
        wall_s=max((c.wall_s for c in children.values()), default=0.0))
    outcome.versions = versions
    outcome.replans = replans
    outcome.out = out
    if replans:
        outcome.out_of_reach = dict(replans[-1].dropped)
    summary = summarise(plan, records, outcome.failure, wall, outcome.versions, outcome)
    files = write_outputs(plan, summary, out_dir, outcome)
    files["log"] = merged
    d = json.loads(files["summary"].read_text(encoding="utf-8"))
    d["processes"] = {c.agent: {"exit": c.code, "cpu_s": round(c.cpu_s, 3),
                                "user_s": round(c.user_s, 3), "system_s": round(c.system_s, 3),
                                "wall_s": round(c.wall_s, 3),
                                "lost_seen": (results.get(c.agent) or {}).get("lost", []),
                                "killed_unix": c.killed_unix}
                      for c in children.values()}
    files["summary"].write_text(json.dumps(d, indent=1) + "\n", encoding="utf-8")
    ok = outcome.ok and summary.ok and bool(wall.get("ok"))
    return RunResult(ok, [], "", outcome, summary, files)


def _versions(plan, agents_dir: Path, results: dict) -> tuple[list, list]:
    """Every plan version with its take-over time, and the re-plans, from the survivor
    that flew the most versions (all survivors built the same ones)."""
    from executive.replan import Replan

    def written(kv) -> int:
        return sum(1 for d in kv[1].get("replans") or []
                   if (agents_dir / kv[0] / f"plan-{d['version']}.json").exists())
    best = max(results.items(), key=written, default=None)
    if best is None or not best[1].get("replans"):
        return [(0.0, plan)], []
    a, r = best
    versions = [(0.0, plan)]
    replans = []
    times = r.get("versions_t") or []
    for k, d in enumerate(r["replans"]):
        rp = Replan(**d)
        replans.append(rp)
        path = agents_dir / a / f"plan-{rp.version}.json"
        if not rp.error and path.exists():
            t = times[len(versions)] if len(versions) < len(times) else rp.t_s
            versions.append((t, _read_version(path)))
    return versions, replans


def _read_version(path: Path):
    """A re-planned version an agent wrote, for the summary (a brick carried at the
    re-plan has pile index -1: no pick left)."""
    from planner.plan import plan_from_dict

    d = json.loads(path.read_text(encoding="utf-8"))
    return plan_from_dict(d, str(path))


def run_demo_distributed(mission_path: str | None, out_dir: Path, speedup: float = 5.0,
                         flavour: str | None = None, progress: bool = True,
                         say: Callable[[str], None] = print, realism=None, faults=None,
                         kill: tuple[str, float] | None = None) -> int:
    """`mortar demo --distributed`: exit codes as `mortar demo` (0 right, 1 failed, 2 not
    started)."""
    from executive.demo import _report
    from mortar.paths import DEFAULT_MISSION
    from planner.mission import load_mission
    from sitl_mock.realism import Realism

    started = time.monotonic()
    path = str(mission_path or DEFAULT_MISSION)
    mission = load_mission(path)
    out_dir.mkdir(parents=True, exist_ok=True)
    realism = realism if realism is not None else Realism()
    say(f"starting the SITL mock ({flavour or 'per-config'} flavour) at {speedup:g}x "
        f"speed-up, realism {realism.describe()}")
    result, children = run_distributed(mission, path, out_dir, speedup, flavour, faults,
                                       realism, progress, say, kill)
    for c in sorted(children, key=lambda c: c.agent):
        say(f"process {c.agent}: exit {c.code}, CPU {c.cpu_s:.2f} s (user {c.user_s:.2f} + "
            f"system {c.system_s:.2f}) in {c.wall_s:.1f} s wall")
    return _report(result, out_dir, started, say)


def cmd_demo_distributed(args, realism, say) -> int:
    """The `mortar demo --distributed` options (those the distributed demo does not take
    are refused by name)."""
    unsupported = [flag for flag, given in (("--view", args.view is not None),
                                            ("--solver", args.solver != "gpgp"),
                                            ("--model", args.model is not None))
                   if given]
    if unsupported:
        print(f"error: demo --distributed: {', '.join(unsupported)} not available with "
              "--distributed (the agents plan with GPGP and fly without the view)",
              file=sys.stderr)
        return 2
    faults = None
    if args.faults:
        from planner.fields import InputError
        from sitl_mock.faults import Faults
        try:
            faults = Faults.from_yaml(args.faults)
        except InputError as exc:
            say("demo failed: bad faults file: " + "; ".join(str(p) for p in exc.problems))
            return 2
        except Exception as exc:  # noqa: BLE001 - one clear line, no traceback
            say(f"demo failed: faults file {args.faults}: {str(exc).splitlines()[0]}")
            return 2
    return run_demo_distributed(args.mission, Path(args.output), args.speedup, args.flavour,
                                not args.quiet, say, realism, faults)
