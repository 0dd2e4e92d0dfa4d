"""The Simulation: every vehicle of a mission's team on its UDP port, the brick world, and one
shared simulated clock, run by one background thread."""

from __future__ import annotations

import logging
import select
import threading
import time
from dataclasses import dataclass

from planner.mission import Mission
from sitl_mock.clock import SimClock
from sitl_mock.faults import Faults
from sitl_mock.frames import DEFAULT_ORIGIN, Geo
from sitl_mock.link import Endpoint
from sitl_mock.realism import Realism
from sitl_mock.signing import VehicleSigning
from sitl_mock.timings import Timings
from sitl_mock.vehicle import Vehicle
from sitl_mock.world import World, WorldReport

log = logging.getLogger(__name__)

MAX_SLEEP_S = 0.25        # wall: the loop notices stop() at least this often
IDLE_STEP_WALL_S = 0.1    # wall: how often an idle simulation catches its clock up
OVER_PERIOD_S = 0.1       # sim: how often "which brick is each vehicle over" is updated


@dataclass(frozen=True)
class Connection:
    """Where a client reaches one simulated vehicle."""

    agent: str
    system_id: int
    host: str
    port: int
    flavour: str
    kind: str

    @property
    def url(self) -> str:
        """The client's URL (it sends to the vehicle's port)."""
        return f"udpout://{self.host}:{self.port}"


class Simulation:
    """Vehicles + world + clock.  Thread-safe accessors; use as a context manager."""

    def __init__(self, mission: Mission, speedup: float = 10.0, flavour: str | None = None,
                 faults: Faults | None = None, host: str = "127.0.0.1",
                 ports: dict[str, int] | None = None, signing=None,
                 realism: Realism | None = None, timings: Timings | None = None,
                 collision_radius_m: float | None = None):
        self.mission = mission
        # realistic by default (sitl_mock.realism); Realism.ideal() for exact dynamics
        self.realism = realism if realism is not None else Realism()
        self.timings = timings or Timings()
        self.timings.validate()
        self.faults = faults or Faults()
        self.clock = SimClock(speedup)
        self.host = host
        self.dt = min(0.05, max(0.02, speedup * 0.002))
        self.world = World(mission, self.faults.gripper_failure_p, self.faults.seed,
                           faults=self.faults, collision_radius_m=collision_radius_m)
        o = mission.origin
        self.geo = Geo(o.lat, o.lon, o.alt) if o else Geo(*DEFAULT_ORIGIN)
        self.lock = threading.RLock()
        self.endpoints: dict[int, Endpoint] = {}
        self._by_endpoint: dict[int, list[Vehicle]] = {}
        self.vehicles: dict[str, Vehicle] = {}
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t = 0.0
        self.error: BaseException | None = None
        self.collision = None          # the first Collision (sitl_mock.world), if any
        self.busy_s = 0.0          # wall seconds spent working (not waiting in select)
        self.steps = 0
        self.wakeups = 0
        self._active = True
        self._next_over = 0.0
        self._started_wall: float | None = None
        ports = ports or {}
        try:
            for cfg in mission.agents:
                port = ports.get(cfg.id, cfg.port if cfg.port is not None else 0)
                ep = self.endpoints.get(port) if port else None
                if ep is None:
                    ep = Endpoint(host, port, loss=self.faults.packet_loss,
                                  latency_s=self.faults.latency_s,
                                  outage=lambda: self.faults.in_outage(self.clock.now()),
                                  seed=self.faults.seed)
                    self.endpoints[ep.port] = ep
                    self._by_endpoint[ep.port] = []
                v = Vehicle(cfg, flavour or cfg.autopilot, self.clock, self.world, self.faults,
                            ep, self.geo, self.realism, self.timings)
                v.world_changed = self._gripper_changed
                if signing is not None and signing.mode != "off":
                    v.signing = VehicleSigning(signing.mode, signing.keys.get(cfg.id), v.mav)
                    self.world.signing[cfg.id] = v.signing.counts
                self.vehicles[cfg.id] = v
                self._by_endpoint[ep.port].append(v)
        except Exception:
            self._close()
            raise

    @classmethod
    def from_mission(cls, mission: Mission, speedup: float = 10.0, flavour: str | None = None,
                     faults: Faults | None = None, host: str = "127.0.0.1",
                     ports: dict[str, int] | None = None, signing=None,
                     realism: Realism | None = None, timings: Timings | None = None,
                     collision_radius_m: float | None = None) -> "Simulation":
        """All vehicles of the mission's team; flavour None = each agent config's autopilot;
        ports overrides agent ports (0 = any free port); signing: a sitl_mock.signing.SimSigning;
        realism None = Realism() defaults; timings: arm cycles and locate (default: the
        mission's timing, as the plan assumes); collision_radius_m: two vehicles closer than
        this collide (default: the sum of their radius_m)."""
        return cls(mission, speedup, flavour, faults, host, ports, signing, realism, timings,
                   collision_radius_m)

    # --- lifecycle -----------------------------------------------------------------------
    def start(self) -> "Simulation":
        if self._thread is None:
            self.clock.start()
            self._thread = threading.Thread(target=self._run, name="sitl-mock", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._close()

    def _close(self) -> None:
        for ep in self.endpoints.values():
            ep.close()

    def __enter__(self) -> "Simulation":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # --- views ---------------------------------------------------------------------------
    def vehicle(self, agent_id: str) -> Vehicle:
        """The simulated vehicle of `agent_id` (position ENU, yaw, armed, mode_name, ...)."""
        try:
            return self.vehicles[agent_id]
        except KeyError:
            raise KeyError(f"no vehicle {agent_id!r} (team: {', '.join(self.vehicles)})") from None

    def connections(self) -> list[Connection]:
        return [Connection(v.id, v.system_id, self.host, v.port, v.flavour.name, v.kind)
                for v in self.vehicles.values()]

    def world_report(self) -> WorldReport:
        with self.lock:
            return self.world.report()

    def add_client(self, agent_id: str, host: str, port: int) -> None:
        """Also send this vehicle's traffic to host:port (for clients that listen, udpin)."""
        with self.lock:
            self.vehicles[agent_id].endpoint.add_peer((host, port))

    def sim_time(self) -> float:
        return self._t

    def wait_until(self, sim_t: float, timeout_wall: float = 60.0) -> bool:
        """Block until the simulation has stepped past `sim_t` simulated seconds."""
        end = time.monotonic() + timeout_wall
        while self._t < sim_t:
            if time.monotonic() > end or not self.running:
                return False
            time.sleep(0.002)
        return True

    # --- the loop ------------------------------------------------------------------------
    def _gripper_changed(self, agent: str) -> None:
        v = self.vehicles.get(agent)
        if v is not None:
            v.gripper_changed()

    def _run(self) -> None:
        try:
            self._started_wall = time.monotonic()
            socks = list(self.endpoints.values())
            while not self._stop.is_set():
                t0 = time.monotonic()
                with self.lock:
                    self._iterate()
                    wake = self._next_wake()
                self.busy_s += time.monotonic() - t0
                # sleep until something is due: a stream, a physics step, a delayed datagram,
                # a mission re-request -- or a datagram arrives (select wakes on it)
                timeout = min(MAX_SLEEP_S, max(0.0, wake - time.monotonic()))
                self.wakeups += 1
                try:
                    select.select(socks, [], [], timeout)
                except (OSError, ValueError):
                    if self._stop.is_set():
                        break
                    raise
        except BaseException as exc:   # keep the failure for whoever looks
            self.error = exc
            log.exception("the simulation thread stopped")
            raise

    def active(self) -> bool:
        """Something moves or someone listens: physics then runs at dt.  Otherwise (no
        client, every vehicle disarmed and at rest, no brick carried) nothing can change but
        the battery's linear drain, so the clock is caught up in one step per wake-up."""
        if any(ep_has_peers(ep) for ep in self.endpoints.values()):
            return True
        for v in self.vehicles.values():
            if v.armed or v.pending_grip is not None or any(abs(x) > 1e-9 for x in v.velocity) \
                    or abs(getattr(v.dyn, "yaw_speed", 0.0)) > 1e-9:
                return True
            if v.kind == "uav" and not v.dyn.on_ground:
                return True
        return any(b.state == "carried" or b.holders for b in self.world.bricks.values())

    def _next_wake(self) -> float:
        """Wall time (monotonic) of the next thing due."""
        now = time.monotonic()
        speedup = self.clock.speedup
        if self._active:
            wake = now + max(0.0, self._t + self.dt - self.clock.now()) / speedup
        else:
            wake = now + IDLE_STEP_WALL_S
        for v in self.vehicles.values():
            if ep_has_peers(v.endpoint):
                wake = min(wake, v.streams.next_due())
            up = v.mission.upload
            if up is not None:
                wake = min(wake, up.deadline)
        for ep in self.endpoints.values():
            for heap in (ep._delayed_in, ep._delayed_out):
                if heap:
                    wake = min(wake, heap[0][0])
        return wake

    def _iterate(self) -> None:
        for port, ep in self.endpoints.items():
            msgs = ep.receive()
            for m in msgs:
                for v in self._by_endpoint[port]:
                    v.handle(m)
        target = self.clock.now()
        self._active = self.active()
        if self._active:
            steps = 0
            while self._t + self.dt <= target and steps < 50:
                self._step(self._t + self.dt, self.dt)
                steps += 1
            if steps == 50:       # far behind (a stall): do not try to catch up in small steps
                self._step(target, max(self.dt, target - self._t))
        elif target > self._t:    # at rest: one step to now (see active())
            self._step(target, target - self._t)
        now_wall = time.monotonic()
        for v in self.vehicles.values():
            if ep_has_peers(v.endpoint):
                v.send_streams(now_wall)
            v.mission.poll()
        for ep in self.endpoints.values():
            ep.flush()

    def _step(self, t: float, dt: float) -> None:
        for v in self.vehicles.values():
            v.step(t, dt)
        grips = {v.id: (v.grip_point(), v.yaw) for v in self.vehicles.values()}
        kinds = {v.id: v.kind == "ugv" for v in self.vehicles.values()}
        for agent in self.world.update(t, grips, kinds):
            self._gripper_changed(agent)
        if t >= self._next_over:
            self.world.track_over(t, grips)
            self._next_over = t + OVER_PERIOD_S
        for v in self.vehicles.values():
            v.grip_step(t)
        for c in self.world.track_separation({v.id: v.position for v in self.vehicles.values()},
                                             t):
            # a collision ends the run: both vehicles are lost (as a `die` fault)
            self.collision = self.collision or c
            log.warning("collision: %s and %s %.2f m apart at t=%.1f", c.a, c.b, c.distance_m, t)
            for agent in (c.a, c.b):
                self.faults.die.setdefault(agent, t)
        self._t = t
        self.steps += 1

    def stats(self) -> dict:
        """Load of the simulation thread: busy fraction and the real-time factor it could reach."""
        wall = 0.0 if self._started_wall is None else time.monotonic() - self._started_wall
        busy = self.busy_s / wall if wall > 0 else 0.0
        return {"wall_s": round(wall, 3), "sim_s": round(self._t, 3), "speedup": self.clock.speedup,
                "steps": self.steps, "dt": self.dt, "busy_fraction": round(busy, 4),
                "rtf_capacity": round(self.clock.speedup / busy, 1) if busy > 0 else None,
                "datagrams_sent": sum(ep.sent for ep in self.endpoints.values()),
                "datagrams_received": sum(ep.received for ep in self.endpoints.values())}


def ep_has_peers(ep: Endpoint) -> bool:
    return bool(ep.peers or ep.fixed_peers)
