"""The message log for people: one readable line per message (`mortar plan --trace`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable


def _short(agents: Iterable[str]) -> str:
    return "+".join(agents)


def summary(entry: dict[str, Any]) -> str:
    """What a logged message says, in a few words."""
    kind, body = entry["type"], entry["payload"]
    if kind == "Hello":
        return f"{body['agent_type']}, carry slot {body['carry_capacity']}"
    if kind == "Assessment":
        tasks = body["tasks"]
        opts = sum(len(t["options"]) for t in tasks)
        return f"{len(tasks)} tasks, {opts} options: " + ", ".join(t["brick"] for t in tasks[:8]) \
            + (" …" if len(tasks) > 8 else "")
    if kind == "Decisions":
        ds = body["decisions"]
        if not ds:
            return f"{body['stage']}: nothing to referee"
        return f"{body['stage']}: " + ", ".join(f"{d['brick']}→{_short(d['agents'])}" for d in ds)
    if kind == "TradeProposals":
        ps = body["proposals"]
        if not ps:
            return f"round {body['round']}: no improving move"
        return f"round {body['round']}: " + "; ".join(
            f"{p['kind']} " + ",".join(f"{m['brick']}→{_short(m['agents'])}" for m in p["moves"][:4])
            + (" …" if len(p["moves"]) > 4 else "") + f" (+{p['gain']:.4g})" for p in ps)
    if kind == "Commitments":
        ends = ", ".join(f"{c['action']}({c['brick']}) ends {c['end']:.1f}" for c in body["ends"][:4])
        ready = ", ".join(f"ready {r['brick']} at {r['time']:.1f}" for r in body["ready"][:2])
        more = len(body["ends"]) > 4 or len(body["ready"]) > 2
        what = "; ".join(x for x in (ends, ready) if x) or "no change"
        return f"round {body['round']}{'' if body['changed'] else ' (settled)'}: {what}" \
            + (" …" if more else "")
    if kind == "Schedules":
        return f"{body['stage']}: " + ", ".join(
            f"{t['brick']}@{t['starts'][0]:.1f}" for t in body["tasks"])
    return json.dumps(body, separators=(",", ":"))[:120]


def format_line(entry: dict[str, Any]) -> str:
    to = entry["recipients"]
    dest = "all" if len(to) > 1 else (to[0] if to else "-")
    return (f"{entry['seq']:>5} {entry['phase']:<11} {entry['sender']:>6} → {dest:<6} "
            f"{entry['type']:<15} {summary(entry)}")


def write_log(log: list[dict[str, Any]], path: str | Path) -> None:
    """The full log as JSON lines (.jsonl) or one JSON list (other suffixes)."""
    path = Path(path)
    if path.suffix == ".jsonl":
        text = "".join(json.dumps(e, separators=(",", ":")) + "\n" for e in log)
    else:
        text = json.dumps(log, indent=1) + "\n"
    path.write_text(text, encoding="utf-8")
