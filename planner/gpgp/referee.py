"""The referee's decisions (paper III-B and III-C), as pure functions of the shared view.

The referee of a redundant task is the lexicographically smallest agent among its
holders.  Complex redundancy (a joint brick): an agent × end matrix of ratings, solved
by branch and bound.  Simple redundancy: R = α r_Q + β r_D + γ r_C over the competing
options, r1 its min–max, r2 from the market allocation S (binary) or from the end times
S gives each candidate (the authors' code, with the threshold), R_total = δ r1 + (1 − δ) r2;
the highest total wins, the others drop the task.
"""

from __future__ import annotations

from typing import Sequence

from planner.gpgp.assignment import solve_assignment
from planner.gpgp.messages import Decision, Rating
from planner.gpgp.rating import (Assessed, best, criteria_rating, r2_binary,
                                 r2_endtime, total_rating)
from planner.mission import Criteria
from planner.problem import FlatBrick


def holders(brick: FlatBrick, options: Sequence[int] | None = None) -> list[str]:
    """Every agent that appears in one of the (given) options of a brick, sorted."""
    idx = range(len(brick.options)) if options is None else options
    return sorted({a for k in idx for a in brick.options[k].agents})


def referee(brick: FlatBrick, options: Sequence[int] | None = None) -> str:
    return holders(brick, options)[0]


def is_joint(brick: FlatBrick) -> bool:
    return any(o.joint for o in brick.options)


def end_assessments(brick: FlatBrick) -> dict[str, Assessed]:
    """What each candidate carrier of a joint brick assessed for one end (its own share)."""
    out: dict[str, Assessed] = {}
    for o in brick.options:
        if not o.joint:
            continue
        n = len(o.agents)
        for i, a in enumerate(o.agents):
            if a in out:
                continue
            d = sum(o.agent_durations[i]) if o.agent_durations else o.duration
            c = o.agent_costs[i] if o.agent_costs else o.cost / n
            out[a] = Assessed(o.quality / n, d, c)
    return out


def complex_decision(brick: FlatBrick, criteria: Criteria, delta: float,
                     preferred: tuple[str, ...] | None = None) -> tuple[Decision, int]:
    """Assign carriers to the ends of a joint brick maximising the sum of ratings.

    Ratings are R_i(j) of each agent for each end; with `preferred` carriers (mortar: the
    pair the market allocation S chose) they are R_total = δ r1 + (1 − δ) r2 with r2 = 1
    for the preferred carriers.  Returns the decision and the chosen option index."""
    joint = [k for k, o in enumerate(brick.options) if o.joint]
    n = len(brick.options[joint[0]].agents)
    ends = end_assessments(brick)
    agents = sorted(ends)
    cands = [ends[a] for a in agents]
    R = criteria_rating(cands, criteria.alpha, criteria.beta, criteria.gamma)
    if preferred is None:
        r1, r2, total = R, [0.0] * len(agents), list(R)
    else:
        r2 = [1.0 if a in preferred else 0.0 for a in agents]
        r1, total = total_rating(R, r2, delta)
    # ends are interchangeable in this domain, but the matrix keeps one column per end
    matrix = [[total[i]] * n for i in range(len(agents))]
    result = solve_assignment(matrix)
    chosen: list[str | None] = [None] * n
    for i, col in enumerate(result.columns):
        if col is not None:
            chosen[col] = agents[i]
    group = tuple(sorted(a for a in chosen if a is not None))
    option = next((k for k in joint if tuple(sorted(brick.options[k].agents)) == group), None)
    if option is None:
        raise ValueError(f"{brick.id}: no joint option for carriers {'+'.join(group)}")
    ratings = tuple(Rating((a,), end, R[i], r1[i], r2[i], total[i])
                    for end, a in enumerate(chosen) if a is not None
                    for i in [agents.index(a)])
    return Decision(brick.id, tuple(brick.options[option].agents), ratings), option


def simple_decision(brick: FlatBrick, candidates: Sequence[int], criteria: Criteria,
                    delta: float, mode: str, preferred: int | None = None,
                    finish: dict[int, float] | None = None, threshold: float = 0.05,
                    ) -> tuple[Decision, int]:
    """The referee's choice among the candidate options of one brick (one carrier each).

    mode "binary": r2 = 1 for the option S allocated (`preferred`); mode "endtime": r2
    from the end time each option would have in S (`finish`), zero under the threshold."""
    cands = [brick.options[k] for k in candidates]
    R = criteria_rating([Assessed(o.quality, o.duration, o.cost) for o in cands],
                        criteria.alpha, criteria.beta, criteria.gamma)
    if mode == "endtime":
        r2 = r2_endtime([finish[k] for k in candidates], threshold)
    else:
        pos = candidates.index(preferred) if preferred in candidates else None
        r2 = r2_binary(len(candidates), pos)
    r1, total = total_rating(R, r2, delta)
    names = ["+".join(o.agents) for o in cands]
    w = best(total, r2, names)
    ratings = tuple(Rating(tuple(o.agents), -1, R[i], r1[i], r2[i], total[i])
                    for i, o in enumerate(cands))
    return Decision(brick.id, tuple(cands[w].agents), ratings), candidates[w]


