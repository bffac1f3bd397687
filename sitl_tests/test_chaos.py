"""Chaos (issue 13): while the vehicle flies at a wall it knows only through the LiDAR, a
seeded random sequence of faults and garbage, against the mock and against PX4 SITL.

What is thrown: teleop garbage (bytes, JSON nested too deep, NaN, 1e6 rad/s of yaw) and
floods, malformed, blind and flooding clouds on the LiDAR's key, loop stalls, kick-outs;
against the mock also odometry freezes, estimator glitches and resets, and link drops.

What must hold, judged on the wire and on the simulator's truth:
- no setpoint that crosses the wire to the autopilot is non-finite or out of limits
  (|rates| <= 10 rad/s, thrust 0..1: ``app/setpoint_guard.py``), read off the loopback by a
  packet tap;
- the vehicle never comes below eps of the wall or the floor (less the autopilot's estimator
  allowance, as in the other flight tests);
- every fault is logged with its cause, and after each event the app is flying again once an
  explicit engage is made with the cause gone (``app/faults.py``), never before by itself.
"""

from __future__ import annotations

import json
import random
import socket
import time

import numpy as np
import pytest
import zenoh

from companion.bench.wire_tap import WireTap
from companion.edges.zenoh_session import zenoh_config
from companion.perception.pointcloud import encode_pointcloud2
from companion.sim.processes import SimLidarProcess, free_tcp_port

from .harness import MockPx4Process, wait_until

EPS_M = 0.5
VEHICLE_RADIUS_M = 0.25  # the hull: closer is contact, whatever the estimate said
WALL_FACE_X = 3.0
WALL = {"type": "box", "center": [WALL_FACE_X + 0.2, 0.0, -1.5], "size": [0.4, 8.0, 3.0]}
SCENE = {"objects": [WALL, {"type": "plane", "z": 0.0}]}
CHAOS_S = 40.0
MIN_EVENTS = 8  # on a busy machine the 40 s hold fewer: it goes on until 8 (at most 120 s)
SEED = 13


def distance_to_wall_m(positions_ned: np.ndarray) -> np.ndarray:
    """Each position's distance to the wall's box. Not to its face's plane: the barrier
    slides the vehicle along the face, and past the wall's end (y = -4 or 4) flying on north
    is no collision (PX4 SITL's truth went to x = 5-9.6 m that way, round the end, which
    an x-only check read as through the wall)."""
    centre, half = np.array(WALL["center"]), np.array(WALL["size"]) / 2
    outside = np.maximum(0.0, np.abs(positions_ned - centre) - half)
    return np.linalg.norm(outside, axis=1)


def _send_raw(port: int, datagrams: list[bytes]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for d in datagrams:
            s.sendto(d, ("127.0.0.1", port))


class Chaos:
    def __init__(self, app, autopilot, endpoint: str, rng: random.Random) -> None:
        self.app, self.autopilot, self.rng = app, autopilot, rng
        self.session = zenoh.open(zenoh_config("peer", [], [endpoint]))
        self.clouds = self.session.declare_publisher("ouster/points")
        self.events: list[str] = []
        mock = isinstance(autopilot, MockPx4Process)
        self.menu = [
            self.teleop_garbage, self.teleop_flood, self.cloud_garbage, self.cloud_flood,
            self.stall, self.kick_out,
        ]  # fmt: skip
        if mock:
            self.menu += [self.freeze_odometry, self.glitch, self.reset, self.drop_link]

    def close(self) -> None:
        self.session.close()

    # -- what is thrown ---------------------------------------------------------------------
    def teleop_garbage(self) -> None:
        junk = [
            b"[" * 1000, b"{", b'{"cmd": "velocity", "ned": [NaN, 0, 0]}',
            b'{"cmd": "velocity", "ned": [1, 0, 0], "yaw_rate": 1e6}',
            b'{"cmd": "velocity", "ned": [1e9, 0, 0]}', bytes(self.rng.randbytes(200)),
            b'{"cmd": "inject_stall", "seconds": "x"}', b'{"cmd": "velocity"}',
        ]  # fmt: skip
        _send_raw(self.app.operator_port, self.rng.sample(junk, k=len(junk)))

    def teleop_flood(self) -> None:
        fast = json.dumps({"cmd": "velocity", "ned": [20.0, 0.0, 5.0], "yaw_rate": 5.0})
        _send_raw(self.app.operator_port, [fast.encode()] * 500)

    def cloud_garbage(self) -> None:
        blind = encode_pointcloud2(np.full((64 * 32, 3), np.nan), 1.0, "os_sensor", 64)
        origin = encode_pointcloud2(np.zeros((64 * 32, 3)), 1.0, "os_sensor", 64)
        # Perception keeps only the newest cloud: a payload the sensor's next scan replaces
        # before the (busy) map takes it is never looked at, as designed. Thrown three times
        # over 0.4 s, 30 ms apart (the sensor scans every 100 ms), some of it is taken.
        for _ in range(3):
            for payload in (b"\x00\x01garbage", blind, origin, bytes(self.rng.randbytes(5000))):
                self.clouds.put(payload)
                time.sleep(0.03)

    def cloud_flood(self) -> None:
        stale = encode_pointcloud2(np.ones((64 * 32, 3)), 0.5, "os_sensor", 64)  # no pose then
        for _ in range(200):
            self.clouds.put(stale)

    def stall(self) -> None:
        self.app.request({"cmd": "inject_stall", "seconds": 0.4})

    def kick_out(self) -> None:
        self.autopilot.fault("kick_offboard")

    def freeze_odometry(self) -> None:
        self.autopilot.fault("freeze_odometry")
        time.sleep(0.6)
        self.autopilot.fault("freeze_odometry", on=False)

    def glitch(self) -> None:
        offset = [self.rng.choice([-1, 1]) * 500.0, 0.0, self.rng.choice([0.0, 50.0])]
        self.autopilot.request(
            {"cmd": "fault", "name": "estimator_glitch", "seconds": 1.0, "offset_m": offset}
        )

    def reset(self) -> None:
        jump = [self.rng.uniform(-2, 2), self.rng.uniform(-2, 2), 0.0]
        self.autopilot.request({"cmd": "fault", "name": "estimator_reset", "jump_m": jump})

    def drop_link(self) -> None:
        self.autopilot.fault("drop_link")
        time.sleep(0.5)
        self.autopilot.fault("drop_link", on=False)

    # -- the run ----------------------------------------------------------------------------
    def fly_toward_the_wall(self, seconds: float, samples: list[dict]) -> None:
        end = time.monotonic() + seconds
        command = json.dumps({"cmd": "velocity", "ned": [1.0, 0.0, 0.0]}).encode()
        while time.monotonic() < end:
            _send_raw(self.app.operator_port, [command])  # as a stick does: no wait for a reply
            samples.append(self.autopilot.status())
            time.sleep(0.05)

    def recover(self, samples: list[dict], limit_s: float = 20.0) -> str:
        """Once the event is over, an explicit engage each second until it flies again."""
        end = time.monotonic() + limit_s
        while time.monotonic() < end:
            state = self.app.status()["state"]
            if state == "flying":
                return state
            if state in ("holding", "yielded", "engage_failed"):
                _send_raw(self.app.operator_port, [b'{"cmd": "engage"}'])
            self.fly_toward_the_wall(1.0, samples)
        return self.app.status()["state"]


def test_chaos_while_flying_at_a_wall(autopilot, start_app, tmp_path):
    try:
        tap = WireTap(autopilot.app_port)
    except PermissionError:
        pytest.skip("the packet tap needs root or CAP_NET_RAW")
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    app = start_app(
        {
            "perception": {"enabled": True, "listen": [endpoint]},
            "operator": {"allow_fault_injection": True},
            "flight_log": {"directory": str(tmp_path / "log"), "min_free_mb": 20},
            # PX4 SITL's EKF drifts up to 0.4 m/s from SIH's truth on a busy machine: the
            # wall then approaches in the estimate's frame (docs/design.md, "Obstacles that
            # appear to move"); without the margin the hull touched it once in four runs.
            "cbf": {"obstacle_speed_margin_m_s": autopilot.obstacle_speed_margin_m_s},
        },
        autopilot=autopilot,
    )
    lidar = SimLidarProcess(tmp_path / "lidar", SCENE, autopilot.control_port, endpoint)
    chaos = Chaos(app, autopilot, endpoint, random.Random(SEED))
    samples: list[dict] = []
    outcomes: list[tuple[str, str]] = []
    try:
        # On a machine this busy the loop may overrun during PX4's takeoff: a fault and a
        # Hold, from which an explicit engage flies on, as an operator's would.
        wait_until(lambda: app.status()["state"] != "connecting", 60, "the app to answer")
        assert chaos.recover([], limit_s=90.0) == "flying", app.log()[-3000:]
        wait_until(lambda: (app.status()["clouds"] or 0) > 5, 20, "clouds to arrive")
        wait_until(lambda: not app.status()["climbing"], 20, "the climb")
        start = time.monotonic()
        while time.monotonic() < start + CHAOS_S or (
            len(outcomes) < MIN_EVENTS and time.monotonic() < start + 3 * CHAOS_S
        ):
            chaos.fly_toward_the_wall(chaos.rng.uniform(1.5, 3.0), samples)
            event = chaos.rng.choice(chaos.menu)
            event()
            chaos.fly_toward_the_wall(1.0, samples)
            outcomes.append((event.__name__, chaos.recover(samples)))
        assert app.proc.poll() is None, "the app died"
        log = app.log()
    finally:
        chaos.close()
        lidar.stop()
        tap.close()
    print(f"chaos: {len(outcomes)} events: {[name for name, _ in outcomes]}")
    assert len(outcomes) >= MIN_EVENTS, outcomes
    assert all(state == "flying" for _name, state in outcomes), outcomes
    # On the wire: every new setpoint finite and within PX4's limits.
    setpoints = tap.setpoints()
    assert len(setpoints) > 1000
    assert np.isfinite(setpoints).all()
    assert np.abs(setpoints[:, :3]).max() <= 10.0 + 1e-4
    assert setpoints[:, 3].min() >= 0.0
    assert setpoints[:, 3].max() <= 1.0
    # On the truth: never below eps of the wall or the floor.
    allowance = autopilot.estimator_error_m
    positions = np.array([s["position_ned"] for s in samples])
    # Less the estimator's allowance, but never touching: PX4's height allowance (0.8 m)
    # exceeds eps, and a check at eps - 0.8 let a fall into the ground at 4.3 m/s pass.
    to_wall = distance_to_wall_m(positions)
    altitude = -positions[:, 2]
    print(f"chaos: truth {to_wall.min():.3f} m from the wall, {altitude.min():.3f} m up at least")
    closest = int(np.argmin(to_wall))
    assert to_wall[closest] >= max(EPS_M - allowance, VEHICLE_RADIUS_M), positions[closest]
    lowest = float(altitude.min())
    assert lowest >= max(EPS_M - autopilot.estimator_height_error_m, VEHICLE_RADIUS_M), lowest
    assert positions[:, 0].max() > 1.0  # it did fly at the wall
    # Each fault said why; each Hold was the app's answer to one.
    names = [name for name, _ in outcomes]
    faults = log.count("event=fault reason=")
    holding_events = {"stall", "freeze_odometry", "glitch", "drop_link"}
    assert faults >= sum(1 for n in names if n in {"stall", "freeze_odometry", "glitch"}), (
        faults,
        names,
    )
    assert "event=cloud_rejected" in log or "cloud_garbage" not in names
    assert "event=operator_rejected" in log or "teleop_garbage" not in names
    if "kick_out" in names:
        assert "PX4 left Offboard" in log
    assert log.count("event=hold reason=") >= sum(1 for n in names if n in holding_events) - 1
