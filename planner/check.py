"""The independent plan checker: does a plan file obey the mission's model?

It re-derives the model from the mission and checks the plan from scratch — no solver
code is used — so that every solver is judged the same way:
every brick placed exactly once by an allowed option; the four actions of each brick in
order with the model's durations; the carry slot (an agent never holds two bricks); every
enables relation; joint actions simultaneous on all partners; `after` lists that exist,
are respected and cover every model dependency; targets at the pile and the slot; the
metrics recomputed.  Under the zone model (the plan's `solver.model`; absent: the chain)
also: each action names the zones the model says it holds, and no two bricks' zone holds
overlap in time in any zone (the carriers of a joint brick share one hold).  Against a
live state (planner/state.py) it judges the plan of the rest: no placed brick placed
again, no brick out of reach (e.g. on a missing support) planned, no agent that is out
used, no action before its agent's ready time, no pile position used that is already empty.
Always, from the wall's geometry alone: no brick placed before its supports are in place
or on a support that is neither on the wall nor planned.
"""

from __future__ import annotations

import math
from collections import defaultdict

from planner.domain import ACTIONS, MODELS
from planner.mission import Mission
from planner.plan import Action, Plan
from planner.problem import Problem, derive_problem
from planner.wall import grip_offsets, pile_positions, pile_size

TIME_TOL = 2e-3      # s: plan times are rounded to ms
POSITION_TOL = 2e-3  # m


def check_plan(mission: Mission, plan: Plan, state=None) -> list[str]:
    """Every violation of the model by the plan, one readable line each (empty: valid).

    state: a planner.state.MissionState the plan continues from (None: a fresh mission)."""
    out: list[str] = []
    if plan.mission_sha256 != mission.sha256:
        out.append(f"plan was made for mission sha256 {plan.mission_sha256[:12]}…, this mission "
                   f"file is {mission.sha256[:12]}…")
    c = plan.criteria
    try:
        mission = mission.with_criteria(c.get("alpha"), c.get("beta"), c.get("gamma"),
                                        c.get("delta"))
    except Exception as exc:  # noqa: BLE001 - reported as a violation
        out.append(f"criteria: {exc}")
    model = plan.solver.get("model", "chain")
    if model not in MODELS:
        out.append(f"solver.model: unknown model {model!r} (expected one of: {', '.join(MODELS)})")
        return out
    problem = derive_problem(mission, model=model)
    restricted = None
    if state is not None:
        from planner.state import restrict

        restricted = restrict(problem, state, mission)
        problem = restricted.problem
        out.extend(_against_state(plan, state, restricted))
    out.extend(_supports(plan, state, mission))
    agents = {a.id for a in problem.agents}
    for aid, entry in plan.agents.items():
        if aid not in agents:
            out.append(f"agent {aid} is not in the mission's team")
        for a in entry["actions"]:
            if a.agent != aid:
                out.append(f"{a.id}: listed under {aid} but belongs to {a.agent}")
    actions = [a for a in plan.actions() if a.agent in agents]
    index: dict[str, Action] = {}
    for a in actions:
        if a.id in index:
            out.append(f"{a.id}: duplicate action id")
        index[a.id] = a

    by_brick: dict[str, dict[str, dict[str, Action]]] = defaultdict(lambda: defaultdict(dict))
    for a in actions:
        if a.action not in ACTIONS:
            out.append(f"{a.id}: unknown action '{a.action}'")
            continue
        if a.action in by_brick[a.brick][a.agent]:
            out.append(f"{a.id}: {a.agent} does {a.action} of {a.brick} twice")
        by_brick[a.brick][a.agent][a.action] = a
    known = {b.id for b in problem.bricks}
    for bid in by_brick:
        if restricted is not None and bid in restricted.placed:
            out.append(f"brick {bid}: already placed, planned again")
        elif restricted is not None and bid in restricted.dropped:
            out.append(f"brick {bid}: out of reach ({restricted.dropped[bid]}), yet planned")
        elif bid not in known:
            out.append(f"brick {bid}: not in the mission's wall")

    chosen: dict[str, int] = {}
    for b in problem.bricks:
        doers = tuple(sorted(by_brick.get(b.id, {})))
        if not doers:
            out.append(f"brick {b.id} ({b.colour}): never placed")
            continue
        match = [k for k, o in enumerate(b.options) if tuple(sorted(o.agents)) == doers]
        if not match:
            out.append(f"brick {b.id} ({b.colour}): done by {'+'.join(doers)}, which is not an "
                       f"allowed option ({', '.join('+'.join(o.agents) for o in b.options)})")
            continue
        chosen[b.id] = match[0]
        option = b.options[match[0]]
        for agent in option.agents:
            mine = by_brick[b.id][agent]
            missing = [x for x in ACTIONS if x not in mine]
            if missing:
                out.append(f"brick {b.id}: {agent} lacks {', '.join(missing)}")
                continue
            prev_end = -math.inf
            for k, x in enumerate(ACTIONS):
                a = mine[x]
                if abs((a.end_s - a.start_s) - option.durations[k]) > TIME_TOL:
                    out.append(f"{a.id}: lasts {a.end_s - a.start_s:.3f} s, the model says "
                               f"{option.durations[k]:.3f} s")
                if a.start_s < prev_end - TIME_TOL:
                    out.append(f"{a.id}: starts at {a.start_s:.3f} before the previous action of "
                               f"the brick ends ({prev_end:.3f})")
                if a.start_s < -TIME_TOL:
                    out.append(f"{a.id}: starts before time 0")
                prev_end = a.end_s
                others = tuple(sorted(set(option.agents) - {agent}))
                if tuple(sorted(a.partners)) != others:
                    out.append(f"{a.id}: partners {list(a.partners)}, expected {list(others)}")
        if len(option.agents) > 1:
            for x in ACTIONS:
                acts = [by_brick[b.id][g].get(x) for g in option.agents]
                acts = [a for a in acts if a]
                if acts and (max(a.start_s for a in acts) - min(a.start_s for a in acts) > TIME_TOL
                             or max(a.end_s for a in acts) - min(a.end_s for a in acts) > TIME_TOL):
                    out.append(f"brick {b.id}: joint {x} is not simultaneous on "
                               f"{'+'.join(option.agents)}")

    out.extend(_zones(problem, by_brick, chosen))
    out.extend(_carry_slot(actions))
    out.extend(_precedences(problem, by_brick, chosen, index))
    out.extend(_after(actions, index))
    out.extend(_targets(mission, problem, by_brick, chosen, state))
    out.extend(_metrics(problem, plan, by_brick, chosen))
    return out


def _zones(problem: Problem, by_brick, chosen) -> list[str]:
    """Zone names on the actions, and no two bricks holding one zone at the same time."""
    out = []
    per_zone: dict[str, list[tuple[float, float, str]]] = defaultdict(list)
    for b in problem.bricks:
        if b.id not in chosen:
            continue
        option = b.options[chosen[b.id]]
        held = {h.action: h for h in option.holds}
        for agent in option.agents:
            for a in by_brick[b.id][agent].values():
                h = held.get("PU" if a.action in ("GP", "PU") else "PD")
                want = tuple(h.zones) if h else ()
                if tuple(sorted(a.zones)) != want:
                    out.append(f"{a.id}: zones {list(a.zones)}, the model says {list(want)}")
        for h in option.holds:
            acts = [by_brick[b.id][g].get(h.action) for g in option.agents]
            acts = [a for a in acts if a]
            if not acts:
                continue
            lo = min(a.start_s for a in acts) - h.before
            hi = max(a.end_s for a in acts) + h.after
            for z in h.zones:
                per_zone[z].append((lo, hi, b.id))
    for z in sorted(per_zone):
        items = sorted(per_zone[z])
        for n, (lo1, hi1, b1) in enumerate(items):
            for lo2, hi2, b2 in items[n + 1:]:
                if lo2 >= hi1 - TIME_TOL:
                    break
                if b1 != b2:
                    out.append(f"zone {z}: {b1} holds it {lo1:.3f}–{hi1:.3f} s and {b2} holds "
                               f"it {lo2:.3f}–{hi2:.3f} s: the holds overlap")
    return out


def _carry_slot(actions: list[Action]) -> list[str]:
    out = []
    spans: dict[str, dict[str, list[float]]] = defaultdict(dict)
    for a in actions:
        span = spans[a.agent].setdefault(a.brick, [math.inf, -math.inf])
        if a.action == "GP":
            span[0] = a.start_s
        if a.action == "PD":
            span[1] = a.end_s
    for agent, bricks in spans.items():
        items = sorted((s, e, b) for b, (s, e) in bricks.items() if s < math.inf)
        for (s1, e1, b1), (s2, _e2, b2) in zip(items, items[1:]):
            if s2 < e1 - TIME_TOL:
                out.append(f"{agent}: carry slot overfull — takes {b2} at {s2:.3f} s while still "
                           f"holding {b1} until {e1:.3f} s")
    return out


def _precedences(problem: Problem, by_brick, chosen, index) -> list[str]:
    out = []
    for p in problem.precedences:
        if p.frm[0] not in chosen or p.to[0] not in chosen:
            continue
        src = [x[p.frm[1]] for x in by_brick[p.frm[0]].values() if p.frm[1] in x]
        dst = [x[p.to[1]] for x in by_brick[p.to[0]].values() if p.to[1] in x]
        for d in dst:
            for s in src:
                if d.start_s < s.end_s + p.delay - TIME_TOL:
                    out.append(f"{d.id}: starts at {d.start_s:.3f} s before {s.id} ends at "
                               f"{s.end_s:.3f} s ({p.kind}: {p.frm[1]}({p.frm[0]}) enables "
                               f"{p.to[1]}({p.to[0]}))")
                if not _reaches(d, s.id, index):
                    out.append(f"{d.id}: its `after` does not include {s.id} ({p.kind} "
                               "relation), so an executive would not wait for it")
    return out


def _reaches(action: Action, target: str, index: dict[str, Action]) -> bool:
    seen, stack = set(), list(action.after)
    while stack:
        x = stack.pop()
        if x == target:
            return True
        if x in seen or x not in index:
            continue
        seen.add(x)
        stack.extend(index[x].after)
    return False


def _after(actions: list[Action], index: dict[str, Action]) -> list[str]:
    out = []
    by_agent: dict[str, list[Action]] = defaultdict(list)
    for a in actions:
        by_agent[a.agent].append(a)
        for dep in a.after:
            if dep not in index:
                out.append(f"{a.id}: `after` names unknown action {dep}")
            elif index[dep].end_s > a.start_s + TIME_TOL:
                out.append(f"{a.id}: starts at {a.start_s:.3f} s before {dep} (in its `after`) "
                           f"ends at {index[dep].end_s:.3f} s")
    for agent, acts in by_agent.items():
        for prev, nxt in zip(acts, acts[1:]):
            if nxt.start_s < prev.end_s - TIME_TOL:
                out.append(f"{agent}: {nxt.id} starts before {prev.id} ends (one action at a time)")
            if not _reaches(nxt, prev.id, index):
                out.append(f"{nxt.id}: its `after` does not include the agent's previous action "
                           f"{prev.id}")
    return out


def _close(p: tuple[float, ...], q: tuple[float, ...]) -> bool:
    return all(abs(a - b) <= POSITION_TOL for a, b in zip(p, q))


def _supports(plan: Plan, state, mission: Mission) -> list[str]:
    """Physics, from the wall's geometry alone: every planned brick rests on bricks that
    are on the wall already or are placed (their PD ends) before its own PD starts."""
    from planner.wall import wall_bricks

    placed = set(state.placed) if state is not None else set()
    pd = {a.brick: a for a in plan.actions() if a.action == "PD"}
    out = []
    for b in wall_bricks(mission):
        mine = pd.get(b.id)
        if mine is None:
            continue
        for s in b.supports:
            if s in placed:
                continue
            under = pd.get(s)
            if under is None:
                out.append(f"brick {b.id}: rests on {s}, which is neither on the wall nor "
                           "planned")
            elif under.end_s > mine.start_s + TIME_TOL:
                out.append(f"brick {b.id}: placed from {mine.start_s:.3f} s, before its "
                           f"support {s} is in place ({under.end_s:.3f} s)")
    return out


def _against_state(plan: Plan, state, restricted) -> list[str]:
    out = []
    ready = restricted.problem.ready
    for aid, entry in plan.agents.items():
        st = state.agent(aid)
        if st is not None and not st.available and entry["actions"]:
            out.append(f"agent {aid} is out ({st.reason or 'not available'}), yet has actions")
        for a in entry["actions"]:
            if a.start_s < ready.get(aid, 0.0) - TIME_TOL:
                out.append(f"{a.id}: starts at {a.start_s:.3f} s, before {aid} is ready at "
                           f"{ready[aid]:.3f} s")
    return out


def _targets(mission: Mission, problem: Problem, by_brick, chosen, state=None) -> list[str]:
    out = []
    piles = {c: pile_positions(mission, c, pile_size(mission, c))
             for c in {b.colour for b in problem.bricks}}
    used_picks: dict[str, set[int]] = defaultdict(set)
    carried = set()
    if state is not None:
        carried = {a.carrying for a in state.agents if a.carrying}
        for colour, idx in state.pile_taken.items():
            used_picks[colour].update(idx)
    for b in problem.bricks:
        if b.id not in chosen:
            continue
        option = b.options[chosen[b.id]]
        offsets = grip_offsets(b.geometry.length, len(option.agents))
        pile_heading = math.radians(mission.piles[b.colour].heading_deg)
        wall_heading = math.radians(b.geometry.yaw_deg)
        pick = None
        for g, agent in enumerate(sorted(option.agents, key=lambda x: by_brick[b.id][x]["PD"].grip
                                         if "PD" in by_brick[b.id][x] else 0)):
            acts = by_brick[b.id][agent]
            if len(acts) != len(ACTIONS):
                continue
            grip = acts["PD"].grip
            if not 0 <= grip < len(offsets):
                out.append(f"{acts['PD'].id}: grip {grip} out of range")
                continue
            off = offsets[grip]
            cx, cy, cz = b.geometry.centre
            slot = (cx + off * math.cos(wall_heading), cy + off * math.sin(wall_heading), cz)
            for x in ("GW", "PD"):
                if not _close(acts[x].target, slot):
                    out.append(f"{acts[x].id}: target {list(acts[x].target)} is not the slot "
                               f"grip point {[round(v, 3) for v in slot]}")
            if b.id in carried:          # already picked up: no pile target to check
                continue
            centre = (acts["PU"].target[0] - off * math.cos(pile_heading),
                      acts["PU"].target[1] - off * math.sin(pile_heading), acts["PU"].target[2])
            k = next((i for i, p in enumerate(piles[b.colour]) if _close(p, centre)), None)
            if k is None:
                out.append(f"{acts['PU'].id}: target {list(acts['PU'].target)} is no brick of "
                           f"the {b.colour} pile")
            elif pick is None:
                pick = k
            if not _close(acts["GP"].target, acts["PU"].target):
                out.append(f"{acts['GP'].id}: does not go to where {acts['PU'].id} picks")
        if pick is not None:
            if pick in used_picks[b.colour]:
                out.append(f"brick {b.id}: picks {b.colour} pile brick {pick}, already taken "
                           "by another brick" + (" or emptied before" if state else ""))
            used_picks[b.colour].add(pick)
    return out


def _metrics(problem: Problem, plan: Plan, by_brick, chosen) -> list[str]:
    if len(chosen) != len(problem.bricks):
        return []
    quality = sum(problem.brick(b).options[k].quality for b, k in chosen.items())
    cost = sum(problem.brick(b).options[k].cost for b, k in chosen.items())
    makespan = max((a.end_s for acts in by_brick.values() for x in acts.values()
                    for a in x.values()), default=0.0)
    objective = problem.score(quality, makespan, cost)
    m = plan.metrics
    out = []
    for name, value, tol in (("quality", quality, 1e-3), ("makespan_s", makespan, TIME_TOL),
                             ("cost", cost, 1e-4 * max(1.0, cost)),
                             ("objective", objective, 1e-6)):
        claimed = getattr(m, name)
        if abs(claimed - value) > tol:
            out.append(f"metrics.{name}: plan says {claimed:g}, recomputed {value:g}")
    return out
