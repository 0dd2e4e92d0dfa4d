"""Recovery as policy: what the executive does about a failure of each kind.

`decide(failure, policy, replans)` picks one response from a small table:

    replan     re-plan the rest from the live state (the failing vehicle stays in for a
               missed grasp or a lost brick; for a vehicle loss it is out and, if it still
               answers, lands / holds)
    hold       the failing vehicle holds where it is and is out; the others re-plan
    land       the failing vehicle lands (a UGV holds) and is out; the others re-plan
    safe_stop  every vehicle holds, then every UAV lands (the last resort)

The table's defaults are below; a mission's `recovery.responses` overrides any kind
(docs/executive.md, "Recovery").  Grasp retries happen before any of this, in the UAV
runner (`recovery.gripper_retries`).
"""

from __future__ import annotations

from dataclasses import dataclass

from planner.mission import FAILURE_KINDS, RESPONSES, Recovery

DEFAULT_RESPONSES: dict[str, str] = {
    "grasp_missed": "replan",      # after the retries (a second miss there: pile brick given up)
    "brick_lost": "replan",        # a spare replaces it, or the slot stays empty
    "link_lost": "replan",         # the vehicle is out; its own failsafe acts
    "mode_lost": "replan",         # its failsafe (or a pilot) took over: not fought
    "vehicle_lost": "replan",
    "battery_low": "land",
    "timeout": "replan",           # the vehicle stays in: hover, then the new plan
    "settle_failed": "replan",     # once; the same again on that action: land
    "command_rejected": "replan",  # an ACK lost on a lossy link is common: once, then land
    "internal": "safe_stop",       # a bug of ours: stop everything
}
VEHICLE_KINDS = ("link_lost", "mode_lost", "vehicle_lost", "battery_low")
assert set(DEFAULT_RESPONSES) == set(FAILURE_KINDS)
assert set(DEFAULT_RESPONSES.values()) <= set(RESPONSES)


@dataclass(frozen=True)
class Decision:
    response: str            # replan | hold | land | safe_stop
    agent_out: bool          # the failing vehicle takes no further part
    command: str             # what the failing vehicle is told: "", "LAND" or "HOLD"
    why: str                 # one line for the log


def responses(policy: Recovery | None) -> dict[str, str]:
    out = dict(DEFAULT_RESPONSES)
    if policy is not None:
        out.update(dict(policy.responses))
    return out


def decide(kind: str, policy: Recovery | None, replans: int, answers: bool = True,
           own_failsafe: bool = False, repeats: int = 1) -> Decision:
    """The response to a failure of `kind` after `replans` re-plans so far.

    answers: the failing vehicle's link is alive (it can be told to land or hold);
    own_failsafe: it is in a mode of its own choosing (not fought); repeats: how often
    this vehicle failed this way on this action — a re-plan that keeps the vehicle in is
    tried once, the second time the vehicle lands and is out."""
    if policy is None:
        return Decision("safe_stop", True, "", "no recovery configured")
    if kind not in DEFAULT_RESPONSES:
        kind = "internal"
    response = responses(policy)[kind]
    if response != "safe_stop" and replans >= policy.max_replans:
        return Decision("safe_stop", True, "",
                        f"{kind}: {replans} re-plans already (max_replans {policy.max_replans})")
    if response == "safe_stop":
        return Decision("safe_stop", True, "", f"{kind}: policy says safe_stop")
    tell = answers and not own_failsafe
    if response == "replan" and repeats >= 2 and kind not in VEHICLE_KINDS:
        return Decision("land", True, "LAND" if tell else "",
                        f"{kind} again on the same action: vehicle out (land), re-planning "
                        "among the others")
    if response == "replan":
        if kind in VEHICLE_KINDS:
            return Decision("replan", True, "LAND" if tell else "",
                            f"{kind}: vehicle out, re-planning among the others")
        return Decision("replan", False, "", f"{kind}: re-planning from the live state")
    command = ("HOLD" if response == "hold" else "LAND") if tell else ""
    return Decision(response, True, command,
                    f"{kind}: vehicle out ({response}), re-planning among the others")
