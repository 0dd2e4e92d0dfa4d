"""`mortar bench view-load`: does serving the web view disturb the executive's setpoint
timing?  One demo run in the SITL mock with the live view on; the setpoint-tick lateness
(how late each runner tick ran against its schedule) is compared between a phase with no
client and a phase with N clients connected (real Chromium pages, or plain SSE readers),
in the same run.  The clients run in a separate process, as a browser would.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from bench.report import machine, update_section

SECTION = "view"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
BASELINE = (0.05, 0.40)        # fractions of the planned makespan: no client
LOAD_FROM, LOAD_TO = 0.45, 0.92  # clients connect at LOAD_FROM, leave at LOAD_TO


def tree_cpu_s(root: int) -> float:
    """CPU seconds (user + system) of process `root` and all its living descendants, from
    /proc (Chromium's renderer and GPU processes are grandchildren of the driver)."""
    parent, cpu = {}, {}
    tck = os.sysconf("SC_CLK_TCK")
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parent[int(d.name)] = int(fields[1])
        cpu[int(d.name)] = (int(fields[11]) + int(fields[12])) / tck
    keep, frontier = {root}, [root]
    while frontier:
        pid = frontier.pop()
        for child, ppid in parent.items():
            if ppid == pid and child not in keep:
                keep.add(child)
                frontier.append(child)
    return sum(cpu.get(pid, 0.0) for pid in keep)


_stop = threading.Event()


def _until_stopped(poll) -> None:
    """Wait for SIGTERM (or 900 s), then say the CPU this client process tree used."""
    end = time.monotonic() + 900
    while not _stop.is_set() and time.monotonic() < end:
        poll()
    print(f"cpu {tree_cpu_s(os.getpid()):.3f}", flush=True)


def _clients_chromium(url: str, n: int) -> None:
    from playwright.sync_api import sync_playwright

    signal.signal(signal.SIGTERM, lambda *_: _stop.set())
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            tempfile.mkdtemp(prefix="mortar-view-bench-"), executable_path=CHROMIUM,
            args=CHROMIUM_ARGS, headless=True, viewport={"width": 1400, "height": 1000})
        try:
            pages = [ctx.new_page() for _ in range(n)]
            for page in pages:
                page.goto(url)
            print("clients ready", flush=True)
            _until_stopped(lambda: pages[0].wait_for_timeout(200))
        finally:
            ctx.close()


def _clients_sse(url: str, n: int) -> None:
    import http.client
    from urllib.parse import urlparse

    signal.signal(signal.SIGTERM, lambda *_: _stop.set())
    u = urlparse(url)

    def read() -> None:
        c = http.client.HTTPConnection(u.hostname, u.port, timeout=60)
        c.request("GET", "/events")
        r = c.getresponse()
        while r.readline():
            pass

    for _ in range(n):
        threading.Thread(target=read, daemon=True).start()
    print("clients ready", flush=True)
    _until_stopped(lambda: time.sleep(0.2))


def _stats_line(name: str, s: dict) -> str:
    if not s.get("count"):
        return f"| {name} | 0 | – | – | – |"
    return (f"| {name} | {s['count']} | {s['median_wall_ms']:.2f} | {s['p99_wall_ms']:.2f} | "
            f"{s['max_wall_ms']:.1f} |")


def one_run(mission, plan, speedup: float, clients: int, kind: str, nice: int = 0) -> dict:
    """One demo run with the view on: tick lateness and CPU with no client, then with
    `clients` clients connected (their processes at `nice` scheduling priority)."""
    from executive.demo import fly_in_mock
    from executive.view.live import LiveView
    from executive.view.state import scene_of_mission

    D = plan.metrics.makespan_s
    view = LiveView(scene_of_mission(mission)).start()
    result: dict = {}

    def fly() -> None:
        with tempfile.TemporaryDirectory() as tmp:
            result["run"] = fly_in_mock(mission, plan, Path(tmp), speedup, progress=False,
                                        say=lambda s: None, view=view)

    flight = threading.Thread(target=fly, name="flight", daemon=True)
    flight.start()

    def plan_time() -> float:
        return view.state.t

    def wait_plan_time(t: float) -> bool:
        while flight.is_alive() and plan_time() < t:
            time.sleep(0.05)
        return flight.is_alive()

    child = None
    t_on = t_off = None
    cpu: dict[str, float] = {}

    def mark(name: str) -> None:
        t = os.times()
        cpu[name] = t.user + t.system
        cpu[name + "_wall"] = time.monotonic()

    connected = 0
    clients_cpu = clients_wall = None
    try:
        if wait_plan_time(BASELINE[0] * D):
            mark("base0")
        if wait_plan_time(BASELINE[1] * D):
            mark("base1")
        if wait_plan_time(LOAD_FROM * D):
            spawned = time.monotonic()
            child = subprocess.Popen(
                [sys.executable, "-m", "bench.view_load", f"--child-{kind}", view.url,
                 str(clients)], stdout=subprocess.PIPE, text=True,
                preexec_fn=(lambda: os.nice(nice)) if nice else None)
            child.stdout.readline()                       # "clients ready"
            deadline = time.monotonic() + 30
            while view.hub.clients < clients and time.monotonic() < deadline:
                time.sleep(0.05)
            t_on = plan_time() + 0.5 * speedup            # a margin: the view lags by <= 0.2 s
            mark("load0")
            if wait_plan_time(LOAD_TO * D):
                t_off = plan_time()
                mark("load1")
        connected = view.hub.clients
    finally:
        if child is not None:
            child.terminate()
            clients_wall = time.monotonic() - spawned
            try:
                rest = child.communicate(timeout=30)[0]
                clients_cpu = next((float(x.split()[1]) for x in rest.splitlines()
                                    if x.startswith("cpu ")), None)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        flight.join(timeout=600)
        view.close()

    def share(a: str, b: str) -> float | None:
        if a not in cpu or b not in cpu:
            return None
        return 100 * (cpu[b] - cpu[a]) / max(1e-9, cpu[b + "_wall"] - cpu[a + "_wall"])

    run = result.get("run")
    if run is None or run.outcome is None:
        return {"ok": False, "error": "the run did not complete"}
    ticks = run.outcome.ticks
    return {"ok": run.ok, "run": run, "connected": connected, "t_on": t_on, "t_off": t_off,
            "base": ticks.stats(BASELINE[0] * D, BASELINE[1] * D),
            "load": ticks.stats(t_on, t_off) if t_on is not None and t_off is not None
            else {"count": 0},
            "cpu_base": share("base0", "base1"), "cpu_load": share("load0", "load1"),
            "clients_cpu_s": clients_cpu,
            "clients_wall_s": clients_wall,
            "bytes": len(view.hub.data), "view_cpu_s": view.cpu_s, "updates": view.updates}


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{x:.0f} %"


def main(mission_path: str | None = None, speedup: float = 5.0, clients: int = 3,
         kind: str = "chromium", out: str | None = None, command: str = "",
         repeat: int = 1, nice: int = 0) -> int:
    from executive.demo import plan_for
    from mortar.paths import DEFAULT_MISSION
    from planner.mission import load_mission

    if kind == "chromium" and not Path(CHROMIUM).exists():
        print(f"error: {CHROMIUM} not found (apt-get install chromium), or use --clients-kind sse",
              file=sys.stderr)
        return 2
    mission = load_mission(mission_path or DEFAULT_MISSION)
    plan = plan_for(mission, "gpgp", lambda s: None)
    D = plan.metrics.makespan_s
    what = "Chromium pages" if kind == "chromium" else "SSE readers"
    if nice:
        what += f" at nice {nice}"
    rows, notes, all_ok = [], [], True
    for k in range(1, repeat + 1):
        r = one_run(mission, plan, speedup, clients, kind, nice)
        if "run" not in r:
            print(f"error: run {k}: {r['error']}", file=sys.stderr)
            return 1
        run = r["run"]
        all_ok = all_ok and r["ok"]
        rows.append(_stats_line(f"{k}: no client", r["base"]) + f" {_pct(r['cpu_base'])} |")
        rows.append(_stats_line(f"{k}: {r['connected']} {what}", r["load"])
                    + f" {_pct(r['cpu_load'])} |")
        notes.append(f"run {k}: clients connected from plan time {r['t_on'] or 0:.0f} s to "
                     f"{r['t_off'] or 0:.0f} s, their processes used "
                     + (f"{r['clients_cpu_s']:.1f} s of CPU in their {r['clients_wall_s']:.0f} s "
                        f"({100 * r['clients_cpu_s'] / r['clients_wall_s']:.0f} % of one core, "
                        "start-up included)" if r["clients_cpu_s"] is not None
                        and r["clients_wall_s"] else "an unknown amount of CPU")
                     + f"; {r['bytes'] / 1000:.0f} kB of JSON per update at the end, "
                     f"{r['updates']} updates, view thread CPU {r['view_cpu_s']:.2f} s; "
                     f"{'wall right' if r['ok'] else 'wall NOT right'}, "
                     f"{run.summary.bricks_placed_count}/{run.summary.bricks_planned} bricks"
                     + (f" (failure: {run.summary.failure})" if run.summary.failure else "")
                     + ".")
    body = "\n".join([
        f"## Web view: setpoint-tick lateness with and without {clients} {what}, {speedup:g}x",
        "",
        f"Measured {time.strftime('%Y-%m-%d')} on {machine()}, by "
        f"`{command or 'mortar bench view-load'}`.",
        f"Each run flies {mission.name} in the SITL mock at {speedup:g}x with the live view "
        f"on (5 Hz updates): no client from plan time {BASELINE[0] * D:.0f} s to "
        f"{BASELINE[1] * D:.0f} s, then {clients} {what} (a separate process). Lateness: how "
        "late a runner's tick ran against its schedule, in wall milliseconds (plan-clock "
        f"lateness / speed-up; a setpoint period is {1000 / 20 / speedup:.0f} ms of wall time "
        f"at 20 Hz and {speedup:g}x). CPU: this process (executive, SITL mock, view, server) "
        "in % of one core over the phase.",
        "",
        "| run: phase | ticks | median ms | p99 ms | max ms | CPU |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        *[f"- {n}" for n in notes],
    ])
    print(body)
    if out:
        name = f"{SECTION}-{kind}-{speedup:g}x" + (f"-nice{nice}" if nice else "")
        update_section(name, body, out)
        print(f"updated section '{name}' of {out}", file=sys.stderr)
    return 0 if all_ok else 1


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] in ("--child-chromium", "--child-sse"):
        (_clients_chromium if sys.argv[1] == "--child-chromium" else _clients_sse)(
            sys.argv[2], int(sys.argv[3]))
        raise SystemExit(0)
    raise SystemExit("run it as: mortar bench view-load")
