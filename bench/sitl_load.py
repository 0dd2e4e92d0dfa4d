"""`mortar bench sitl-load`: the SITL mock's process CPU time, idle (no client, 1×) and with
the whole team armed and streaming (10×), measured side by side in one run against the
issue's targets, written to docs/BENCHMARKS.md (section sitl-load)."""

from __future__ import annotations

from bench.report import machine, update_section

IDLE_TARGET = 0.05        # of one core, idle 4-vehicle mock at 1×
STREAM_TARGET = 0.30      # of one core, 4 vehicles streaming at 10×


def measure(mission_path: str, seconds: float, idle_speedup: float = 1.0,
            stream_speedup: float = 10.0) -> list[dict]:
    from planner.mission import load_mission
    from sitl_mock.measure import idle_run, load_run

    mission = load_mission(mission_path)
    return [idle_run(mission, idle_speedup, seconds), load_run(mission, stream_speedup, seconds)]


def render(rows: list[dict], mission: str, command: str) -> str:
    lines = ["## SITL mock load: process CPU, idle and streaming", "",
             f"`{command}` — {mission}, the mock's own process CPU time "
             "(time.process_time) over wall time; the clients of the streaming run are a "
             "separate process. Machine: " + machine() + ".", "",
             "| run | speed-up | vehicles | CPU (of one core) | target | met | physics steps/s "
             "| loop wake-ups/s | datagrams out/s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        target = IDLE_TARGET if r["run"] == "idle" else STREAM_TARGET
        lines.append(f"| {r['run']} | {r['speedup']:g}× | {r['vehicles']} | "
                     f"{100 * r['cpu_fraction']:.1f} % | < {100 * target:g} % | "
                     f"{'yes' if r['cpu_fraction'] < target else 'NO'} | "
                     f"{r['steps_per_wall_s']:g} | {r['wakeups_per_wall_s']:g} | "
                     f"{r.get('datagrams_out_per_wall_s', 0)} |")
    return "\n".join(lines) + "\n"


def main(mission: str, seconds: float, out: str | None, command: str) -> int:
    rows = measure(mission, seconds)
    text = render(rows, mission, command)
    print(text)
    if out:
        update_section("sitl-load", text, out)
        print(f"written to {out}")
    bad = [r for r in rows
           if r["cpu_fraction"] >= (IDLE_TARGET if r["run"] == "idle" else STREAM_TARGET)]
    return 1 if bad else 0
