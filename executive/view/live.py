"""The live view of a run: serves the page while the executive flies the plan.

The executive's thread only appends to a queue (`on_record`, an ExecLog listener); the
view's own thread wakes `rate_hz` times a second, folds what came, reads each runner's
telemetry (no copy, no lock: the link replaces fields atomically), encodes the state once
and hands it to the server's clients.  Nothing here runs on the setpoint tick.
"""

from __future__ import annotations

import collections
import json
import math
import threading
import time

from executive.view.server import DEFAULT_HOST, Hub, Source, ViewServer, wait_for
from executive.view.state import VehicleSnapshot, ViewState

RATE_HZ = 5.0
LANDED = {0: "undefined", 1: "on ground", 2: "in air", 3: "taking off", 4: "landing"}
GRIPPER = {None: "", 0: "open", 1: "closed, empty", 2: "holding"}


class LiveView(Source):
    def __init__(self, scene: dict, host: str = DEFAULT_HOST, port: int = 0,
                 rate_hz: float = RATE_HZ):
        self.hub = Hub()
        self.state = ViewState(scene, mode="live")
        self.period = 1.0 / rate_hz
        self._queue: collections.deque = collections.deque()
        self._executive = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.updates = 0
        self._lock = threading.Lock()
        self.cpu_s = 0.0                           # CPU of the view's own thread
        self.server = ViewServer(self, host, port)

    @property
    def url(self) -> str:
        return self.server.url

    def meta(self) -> dict:
        return {"mode": "live", "mission": self.state.scene.get("mission", "")}

    # -- inputs (any thread) ------------------------------------------------------------------
    def set_plan(self, plan, t: float = 0.0, label: str = "") -> None:
        self._queue.append(("plan", (plan, t, label)))

    def on_record(self, record) -> None:
        """ExecLog listener: called on the executive's thread, so it only queues."""
        self._queue.append(("record", record))

    def attach(self, executive) -> None:
        """Read this executive's runners (telemetry, current action) from now on."""
        self._executive = executive

    def finish(self, summary: dict | None, refused: str = "", extra: dict | None = None) -> None:
        self._queue.append(("finish", (summary, refused, extra)))
        self._update()                             # the end is shown at once

    # -- running ------------------------------------------------------------------------------
    def start(self) -> "LiveView":
        self.server.start()
        self._update()
        self._thread = threading.Thread(target=self._loop, name="view", daemon=True)
        self._thread.start()
        return self

    def _loop(self) -> None:
        cpu0 = time.thread_time()
        while not self._stop.wait(self.period):
            self._update()
            self.cpu_s = time.thread_time() - cpu0

    def _update(self) -> None:
        with self._lock:
            changed = False
            while self._queue:
                kind, item = self._queue.popleft()
                changed = True
                if kind == "record":
                    self.state.apply(item)
                elif kind == "plan":
                    self.state.add_plan(*item)
                else:
                    self.state.finish(*item)
            ex = self._executive
            if ex is not None and not self.state.ended:
                for snap in snapshots(ex):
                    self.state.apply_snapshot(snap)
                    changed = True
            if changed or not self.hub.version:
                self.hub.publish(json.dumps(self.state.to_dict(),
                                            separators=(",", ":")).encode())
                self.updates += 1

    def linger(self, seconds: float | None, say=print) -> None:
        """Keep serving after the run: `seconds` more (None: until Ctrl-C)."""
        if seconds is not None and seconds <= 0:
            return
        say(f"view: still serving {self.url} "
            + ("until Ctrl-C" if seconds is None else f"for {seconds:g} s (Ctrl-C to stop)"))
        wait_for(seconds)

    def close(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=2.0)
        self.server.stop()


def snapshots(executive) -> list[VehicleSnapshot]:
    """One snapshot per runner: what its link last heard and what it is doing."""
    t0 = executive.ctx.t0
    out = []
    for r in executive.runners:
        tel = r.link.tel
        now = r.now
        try:
            pos = r.position()
            yaw = math.degrees(r.yaw()) if tel.attitude_t is not None else None
        except Exception:  # noqa: BLE001 - a half-filled telemetry must not stop the view
            pos, yaw = None, None
        current = r.current.id if r.current else ""
        pending = r.pending.id if r.pending and not r.current else ""
        out.append(VehicleSnapshot(
            r.id, max(0.0, now - t0), pos, yaw, tel.mode, bool(tel.armed), tel.battery_pct,
            bool(r.link.alive(now)) if now else tel.heartbeat_t is not None,
            LANDED.get(tel.landed_state, str(tel.landed_state)),
            GRIPPER.get(tel.gripper, str(tel.gripper)), current, pending))
    return out


def open_view(address: str | None, scene: dict, say=print) -> LiveView | None:
    """Start a live view at `[HOST:]PORT` (None: no view) and say where it is."""
    if address is None:
        return None
    from executive.view.server import parse_address

    host, port = parse_address(address)
    view = LiveView(scene, host, port).start()
    say(f"view: {view.url}")
    return view
