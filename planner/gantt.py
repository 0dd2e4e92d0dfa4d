"""Gantt charts of plans (and of what really happened), drawn as in the paper's Fig. 5–8.

One row per agent; each brick's task split into its actions — GP blue, PU red, GW yellow,
PD green — labelled with the brick; dashed arrows for the enables relations that shaped
the schedule (a dependency on another brick whose end is exactly the action's start).
With `executed`, each agent row gets a second bar line with the executed actions.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from planner.plan import Plan

COLOURS = {"GP": "#3a6fd8", "PU": "#d8413a", "GW": "#f2c84b", "PD": "#3aa655"}
SHAPING_TOL = 0.01  # s


def shaping_edges(plan: Plan) -> list[tuple[str, str]]:
    """(from id, to id) of `after` dependencies on other bricks that bind the start time."""
    index = plan.action_index()
    out = []
    for a in index.values():
        for dep in a.after:
            d = index.get(dep)
            if d and d.brick != a.brick and abs(d.end_s - a.start_s) <= SHAPING_TOL:
                out.append((dep, a.id))
    return out


def draw_gantt(plan: Plan, path: str | Path, executed: list[dict[str, Any]] | None = None,
               mission: Any = None, title: str | None = None,
               versions: list[tuple[float, Plan, str]] | None = None) -> Path:
    """Write the chart to `path` (.png or .svg); returns the path.

    versions: plan versions of an execution that re-planned, as (take-over time, plan,
    label); the plan rows then show each version's actions from where it took over (until
    the next took over), with a vertical line and its label at each take-over."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    path = Path(path)
    agents = list(plan.agents)
    row = {a: i for i, a in enumerate(reversed(agents))}
    height = 0.36 if executed else 0.6
    end = max([plan.metrics.makespan_s] + [float(e["end_s"]) for e in executed or []
                                            if e.get("end_s") is not None]
              + [v[1].metrics.makespan_s for v in versions or []])
    if versions and len(versions) > 1:
        for v in versions:
            for aid in v[1].agents:
                if aid not in row:
                    row[aid] = len(row)
                    agents.insert(0, aid)
    n_actions = len(plan.actions())
    fig, ax = plt.subplots(figsize=(max(10.0, min(40.0, n_actions * 0.12)),
                                    1.0 + 0.9 * len(agents) * (1.6 if executed else 1.0)))
    centre: dict[str, tuple[float, float]] = {}
    spans = [(plan, 0.0, float("inf"))]
    if versions and len(versions) > 1:
        spans = [(v[1], v[0], versions[k + 1][0] if k + 1 < len(versions) else float("inf"))
                 for k, v in enumerate(versions)]
    for k, (shown, t_from, t_to) in enumerate(spans[1:], start=2):
        ax.axvline(t_from, color="#aa0000", linestyle="--", linewidth=0.8)
        ax.text(t_from, -0.75 + 0.12 * (k % 2), f" v{k}: {versions[k - 1][2]}"[:60],
                color="#aa0000", fontsize=6, va="bottom", ha="left", clip_on=False)
    for shown, t_from, t_to in spans:
        for agent, entry in shown.agents.items():
            y = row[agent] + (height / 2 + 0.02 if executed else 0)
            for a in entry["actions"]:
                if len(spans) > 1 and not t_from - 1e-6 <= a.start_s < t_to:
                    continue
                ax.broken_barh([(a.start_s, a.end_s - a.start_s)], (y - height / 2, height),
                               facecolors=COLOURS[a.action], edgecolors="black", linewidth=0.4)
                if a.action == "GW":
                    ax.text((a.start_s + a.end_s) / 2, y, a.brick, ha="center", va="center",
                            fontsize=6, clip_on=True)
                centre[a.id] = (a.start_s, y)
    for src, dst in shaping_edges(plan) if len(spans) == 1 else ():
        index = plan.action_index()
        x0 = index[src].end_s
        y0 = centre[src][1]
        x1, y1 = centre[dst]
        if row[index[src].agent] == row[index[dst].agent] and abs(y0 - y1) < 1e-9:
            continue
        ax.annotate("", xy=(x1, y1), xytext=(x0, y0),
                    arrowprops=dict(arrowstyle="->", linestyle="--", color="#444444",
                                    linewidth=0.6, shrinkA=0, shrinkB=0))
    if executed:
        for e in executed:
            if e.get("start_s") is None or e.get("end_s") is None or e["agent"] not in row:
                continue
            y = row[e["agent"]] - height / 2 - 0.02
            ax.broken_barh([(e["start_s"], e["end_s"] - e["start_s"])], (y - height / 2, height),
                           facecolors=COLOURS.get(e["action"], "grey"), edgecolors="black",
                           linewidth=0.4, hatch="//", alpha=0.3 if e.get("given_up") else 0.85)
    if len(spans) > 1:
        ax.set_ylim(-0.85, len(agents) - 0.4)
    ax.set_yticks(range(len(agents)))
    labels = list(reversed(agents))
    if executed:
        labels = [f"{a}\nplan / flown" for a in labels]
    ax.set_yticklabels(labels)
    ax.set_xlim(0, end * 1.02 + 1)
    ax.set_xlabel("time (s)")
    m = plan.metrics
    ax.set_title(title or f"{plan.mission_name} — {plan.solver.get('name', '?')} "
                 f"({plan.solver.get('variant', '')}): makespan {m.makespan_s:.1f} s, "
                 f"Q {m.quality:g}, C {m.cost:.1f}, F {m.objective:.3f}", fontsize=9, loc="left")
    handles = [Patch(facecolor=c, edgecolor="black", label=k) for k, c in COLOURS.items()]
    if executed:
        handles.append(Patch(facecolor="white", edgecolor="black", hatch="//", label="flown"))
    ax.legend(handles=handles, loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=7,
              ncol=len(handles), frameon=False)
    ax.grid(axis="x", linestyle=":", linewidth=0.5)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
