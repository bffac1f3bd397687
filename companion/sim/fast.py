"""The fast mode of ``companion sim``/``campaign``: the same application code in one process,
on a simulated clock, with no sockets, faster than real time.

What is the same: the app's tick (state machine, teleop source, reference, controller,
safety filter, thrust interface, flight log) is ``CompanionApp.tick``, unchanged, and the
perception pipeline (CDR decode, transform at the scan stamp, voxel map, blind cones,
nearest N) is ``PerceptionWorker.process``, fed the simulated OS0's PointCloud2 bytes.
What stands in: ``SimLink`` replaces MAVSDK and the mocked PX4 (the same vehicle physics and
position controller, PX4's modes reduced to what the app uses: takeoff, Hold, Offboard with
its setpoint-loss failsafe), and the clock is simulated. Not exercised here: MAVLink,
Zenoh, the loop's real-time scheduling; the full mode covers those.
"""

from __future__ import annotations

import asyncio
import math
import tempfile
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..app.app import CompanionApp
from ..app.input_bounds import apply_px4_rate_limits
from ..app.state_machine import State
from ..app.teleop_input import to_ned
from ..config import parse_settings
from ..core.velocity_reference import VelocityCommand
from ..edges.px4 import AutopilotIdentity, Odometry, Px4Status
from ..flightlog.records import cloud_record
from ..perception.build import build_worker
from ..perception.pointcloud import encode_pointcloud2
from ..perception.settings import perception_settings
from .autopilot_control import hold_position
from .estimator_error import EstimatorDrift, EstimatorDriftConfig
from .lidar import SimulatedLidar, lidar_model_of
from .mock_px4 import PX4_DEFAULT_RATE_MAX_DEG_S
from .operators import GOAL_HOLD_S, ScriptedOperator
from .scenario import SIMULATED_APP_BASE, Scenario, app_config
from .scene import Scene
from .vehicle import VehicleConfig, VehiclePhysics, quat_to_rot
from .vision_estimator import EKF2_DEFAULTS

PHYSICS_RATE_HZ = 500.0
SETPOINT_LOSS_S = 1.0  # COM_OF_LOSS_T


class StageCpu:
    """CPU seconds (this process's, not the wall clock's: a shared machine's other load
    does not count) spent in each stage of a fast run, for ``companion bench sim``."""

    def __init__(self) -> None:
        self.seconds: defaultdict[str, float] = defaultdict(float)

    @contextmanager
    def stage(self, name: str):
        t0 = time.process_time()
        try:
            yield
        finally:
            self.seconds[name] += time.process_time() - t0


class SimLink:
    """The Px4Link interface over in-process physics and a reduced PX4 mode logic."""

    def __init__(self, scenario: Scenario, clock: list[float], noise_m: float = 0.002) -> None:
        s = scenario
        self.clock = clock
        self.physics = VehiclePhysics(
            VehicleConfig(
                mass_kg=s.truth.mass_kg,
                hover_throttle=s.truth.hover_throttle,
                wind_ned_m_s=tuple(s.wind_ned_m_s),
                gust_std_m_s=s.gust_std_m_s,
                seed=s.seed,
            )
        )
        north, east = s.start.north_east_m
        self.physics.position_ned = np.array([north, east, 0.0])
        yaw = math.radians(s.start.yaw_deg)
        self.physics.q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        self.mode = "READY"
        self.armed = False
        self.takeoff_altitude_m = 2.5
        self.hold_target = self.physics.position_ned.copy()
        self.hold_yaw = yaw
        self.setpoint: tuple[np.ndarray, float] | None = None
        self.setpoint_s = -math.inf
        self.rng = np.random.default_rng(s.seed)
        self.drift = (
            EstimatorDrift(EstimatorDriftConfig(), s.seed) if s.truth.estimator == "sih" else None
        )
        self.noise_m = noise_m
        self.odometry: Odometry | None = None
        self.px4_thrust: tuple[float, float] | None = None  # ATTITUDE_TARGET's, as PX4's
        self.status_texts: list[tuple[float, str, str]] = []  # PX4's STATUSTEXT: none here
        self.status_text_count = 0
        self.sent_status_texts: list[tuple[float, int, str]] = []  # the app's, to the GCS

    # -- Px4Link ----------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> bool:
        return True

    def send_status_text(self, severity: int, text: str) -> None:
        self.sent_status_texts.append((self.clock[0], severity, text))

    def request_rates(self, odometry_hz: float) -> None:
        pass

    def autopilot_identity(self, timeout_s: float) -> AutopilotIdentity:
        return AutopilotIdentity(0, 0, 0)  # as PX4 SITL reports itself

    def status(self) -> Px4Status:
        landed = "ON_GROUND" if self.physics.on_ground else "IN_AIR"
        return Px4Status(True, self.mode, self.armed, landed, True, True, True)

    @property
    def estimator_flags(self) -> tuple[float, int]:
        """ESTIMATOR_STATUS as PX4 sends it with a position (every output valid)."""
        return (self.clock[0], 511)

    def read_param_int(self, name: str) -> int | None:
        """PX4's EKF2 defaults (GPS, no external odometry)."""
        return EKF2_DEFAULTS.get(name)

    def arm(self) -> None:
        self.armed = True
        self.mode = "HOLD"
        self.hold_target = self.physics.position_ned.copy()

    def take_off(self, altitude_m: float) -> None:
        if not self.armed:
            raise RuntimeError("takeoff refused: not armed")
        self.takeoff_altitude_m = altitude_m
        self.hold_target = self.physics.position_ned.copy()
        self.hold_target[2] = -altitude_m
        self.mode = "TAKEOFF"

    def start_offboard(self) -> None:
        if self.clock[0] - self.setpoint_s > 0.5:
            raise RuntimeError("Offboard refused: no setpoint stream")
        self.mode = "OFFBOARD"

    def hold(self) -> None:
        self.hold_target = self.physics.position_ned.copy()
        self.mode = "HOLD"

    def send_rates_thrust(self, rates_frd_rad_s: np.ndarray, throttle: float) -> None:
        self.setpoint = (np.array(rates_frd_rad_s, dtype=float), float(throttle))
        self.setpoint_s = self.clock[0]

    def close(self) -> None:
        pass

    # -- the simulated autopilot ------------------------------------------------------------
    def step(self, dt_s: float) -> None:
        p, now = self.physics, self.clock[0]
        rates, throttle = np.zeros(3), 0.0
        if self.armed:
            if self.mode == "OFFBOARD" and now - self.setpoint_s > SETPOINT_LOSS_S:
                self.hold()  # PX4's offboard-loss failsafe
            if self.mode == "OFFBOARD" and self.setpoint is not None:
                rates, throttle = self.setpoint
            else:
                rates, throttle = hold_position(p, self.hold_target, self.hold_yaw)
                # PX4's takeoff is done within NAV_MC_ALT_RAD (0.8 m) of the altitude asked
                if self.mode == "TAKEOFF" and abs(p.position_ned[2] - self.hold_target[2]) < 0.8:
                    self.mode = "HOLD"
                    self.hold_target = p.position_ned.copy()
            self.px4_thrust = (now, float(throttle))
        p.step(dt_s, rates, throttle, self.armed)
        if self.drift is not None:
            self.drift.step(dt_s)

    def publish_odometry(self) -> None:
        p = self.physics
        noise = self.rng.normal(0.0, self.noise_m, 3) if self.noise_m > 0 else np.zeros(3)
        position, velocity, R = p.position_ned, p.velocity_ned.copy(), quat_to_rot(p.q)
        if self.drift is not None:
            position, velocity, R = self.drift.apply(position, velocity, R)
        self.odometry = Odometry(
            received_s=self.clock[0],
            time_usec=int(self.clock[0] * 1e6),
            position_ned=position + noise,
            velocity_ned=velocity,
            R_body_to_ned=R,
            rates_frd_rad_s=p.rates_frd.copy(),
        )


async def _inline(fn, *args):
    return fn(*args)


def _settings(scenario: Scenario, filter_enabled: bool, log_dir: Path):
    base: dict = {
        # A loopback URL: the app treats this as a simulator (the filter may be bypassed).
        "px4": {**SIMULATED_APP_BASE["px4"], "takeoff_altitude_m": scenario.altitude_m},
        "filter": {"enabled": filter_enabled},
        "teleop": {"source": "operator"},
        # A simulation on a nearly full disk still logs (the vehicle keeps 500 MB free).
        "flight_log": {"directory": str(log_dir), "min_free_mb": 20},
    }
    return parse_settings(app_config(scenario, base), f"scenario {scenario.name}")


def run_fast(
    scenario: Scenario,
    out_dir: str | Path | None = None,
    filter_enabled: bool = True,
    takeoff_timeout_s: float = 30.0,
) -> dict:
    """One run on the simulated clock; returns the same summary as the full mode."""
    return asyncio.run(_run(scenario, out_dir, filter_enabled, takeoff_timeout_s))


async def _run(scenario, out_dir, filter_enabled, takeoff_timeout_s) -> dict:
    from .run_sim import summarize_run, write_run_files

    tmp = None
    if out_dir is None:
        tmp = tempfile.TemporaryDirectory()
        out_dir = tmp.name
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = _settings(scenario, filter_enabled, out)
    clock = [0.0]
    link = SimLink(scenario, clock)
    app = CompanionApp(params, link)
    app.blocking = _inline
    app.open_edges()  # the flight log; the teleop source is the operator channel
    app.state = State.WAITING_ODOMETRY  # connected: the link is in-process
    if params.settings.px4.rate_limits_from_px4:  # what connecting to PX4 reads
        apply_px4_rate_limits(app, PX4_DEFAULT_RATE_MAX_DEG_S)
    scene = Scene(scenario.scene, threads=1)
    lidar = SimulatedLidar(scene, lidar_model_of(scenario.lidar), seed=scenario.seed)
    worker = build_worker(
        perception_settings(params.settings.perception, log_clouds=True),
        None,
        app.obstacles.publish,
        lambda: None if link.odometry is None else link.odometry.position_ned,
        clock=lambda: clock[0],
        cloud_sink=lambda points, stamp: app.flight_log.put(
            "/cloud", clock[0], cloud_record(clock[0], points, stamp)
        ),
    )
    operator = ScriptedOperator(scenario.operator, scene)
    physics_dt = 1.0 / PHYSICS_RATE_HZ
    tick_every = round(PHYSICS_RATE_HZ / params.settings.loop.rate_hz)
    scan_every = round(PHYSICS_RATE_HZ / 10.0)
    operator_every = round(PHYSICS_RATE_HZ / scenario.operator.rate_hz)
    truth: list[tuple] = []
    collided_at = None
    start = None
    step = 0
    cpu = StageCpu()
    cpu_start = time.process_time()
    try:
        while True:
            clock[0] = step * physics_dt
            link.step(physics_dt)
            if step % tick_every == 0:
                link.publish_odometry()
                odo = link.odometry
                worker.add_pose(odo.time_usec * 1e-6, odo.position_ned, odo.R_body_to_ned)
                with cpu.stage("app ticks"):
                    app.tick(clock[0])
                await asyncio.sleep(0)  # let an engage request (inline) complete
                await asyncio.sleep(0)
            p = link.physics.position_ned
            if step % scan_every == 0 and link.odometry is not None:
                R = quat_to_rot(link.physics.q)
                with cpu.stage("simulated lidar"):
                    points = lidar.scan(p.copy(), R)
                stamp = link.odometry.time_usec * 1e-6  # the autopilot's clock, as on the wire
                with cpu.stage("cloud encoding"):
                    payload = encode_pointcloud2(points, stamp, "os_sensor", lidar.model.beams)
                with cpu.stage("perception"):
                    worker.process(payload)
            if start is None:
                handed_over = app.state == State.FLYING and not app.reference.climbing
                if handed_over and worker.stats.clouds > 3:
                    start = clock[0]
                elif clock[0] > takeoff_timeout_s:
                    state = app.state.value
                    raise RuntimeError(
                        f"{scenario.name}: not flying after {takeoff_timeout_s:g} s ({state})"
                    )
            elif step % operator_every == 0 or step % tick_every == 0:
                t = clock[0] - start
                if step % tick_every == 0:
                    d = float(scene.distance(p)[0])
                    truth.append((clock[0], *p, *link.physics.velocity_ned, d))
                    if d < scenario.vehicle_radius_m and collided_at is None:
                        collided_at = t
                if step % operator_every == 0:
                    message = operator.command(t, p.copy())
                    if message is not None:
                        yaw = math.atan2(*quat_to_rot(link.physics.q)[[1, 0], [0, 0]])
                        app.operator.command = VelocityCommand(
                            to_ned(message, yaw), message.yaw_rate_rad_s, clock[0]
                        )
                if t >= scenario.duration_s or (collided_at is not None and t > collided_at + 1):
                    break
                if operator.finished_s is not None and t > operator.finished_s + GOAL_HOLD_S:
                    break
            step += 1
    finally:
        app.flight_log.close()
    summary = summarize_run(
        scenario, truth, app.flight_log.path, start, {}, collided_at, filter_enabled,
        path=operator.path_report(),
    )  # fmt: skip
    summary["mode"] = "fast"
    summary["simulated_s"] = clock[0]
    # What the pilot's ground station was told (STATUSTEXT, app/ground_notices.py).
    summary["statustexts"] = [[round(t, 2), sev, text] for t, sev, text in link.sent_status_texts]
    # The rest: the 500 Hz physics, the operator, the truth's distance queries, the loop.
    rest = time.process_time() - cpu_start - sum(cpu.seconds.values())
    summary["cpu_s_by_stage"] = {**cpu.seconds, "physics and the rest": rest}
    if tmp is not None:
        tmp.cleanup()
        summary["flight_log"] = None
    else:
        write_run_files(out, summary, truth)
    return summary
