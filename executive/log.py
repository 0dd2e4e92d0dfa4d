"""The execution log: one JSON object per line (time, agent, action id, event, position).

Events: connected, start, done, failed, wait (for after-dependencies), grab, release,
link_lost, safe_state, ... — anything the runners report.  Records are kept in memory for
the summary and written through to the file as they come.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, Any


@dataclass(frozen=True)
class Record:
    t: float                                     # plan clock (s since execution start)
    agent: str
    action: str                                  # action id, or "" for vehicle events
    event: str
    pos: tuple[float, float, float] | None = None  # ENU, m
    detail: str = ""

    def to_json(self) -> str:
        d = asdict(self)
        d["t"] = round(self.t, 3)
        if self.pos is not None:
            d["pos"] = [round(v, 3) for v in self.pos]
        if not self.detail:
            del d["detail"]
        return json.dumps(d)


class ExecLog:
    def __init__(self, path: str | Path | None = None, echo=None):
        self.records: list[Record] = []
        self.path = Path(path) if path else None
        self._fh: IO[str] | None = None
        self.echo = echo                         # callable(Record) for progress output
        self.listeners: list = []                # more callables(Record), e.g. the web view
        if self.path:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "w", encoding="utf-8")

    def add(self, t: float, agent: str, action: str, event: str,
            pos: Any = None, detail: str = "") -> Record:
        rec = Record(float(t), agent, action, event,
                     None if pos is None else tuple(float(v) for v in pos), detail)
        self.records.append(rec)
        if self._fh:
            self._fh.write(rec.to_json() + "\n")
            self._fh.flush()
        if self.echo:
            self.echo(rec)
        for listener in self.listeners:
            listener(rec)
        return rec

    def close(self) -> None:
        if self._fh:
            self._fh.close()
            self._fh = None


def read_log(path: str | Path) -> list[Record]:
    out = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        if line.strip():
            d = json.loads(line)
            pos = d.get("pos")
            out.append(Record(d["t"], d["agent"], d["action"], d["event"],
                              tuple(pos) if pos else None, d.get("detail", "")))
    return out
