"""``companion sim SCENARIO``: the real application, unchanged, against the simulation.

It starts the mocked PX4 (MAVLink over UDP), the simulated OS0-64 (Zenoh), a scripted
operator that publishes teleop over Zenoh like a ground station, and the app with LiDAR
perception and Zenoh teleop, exactly as on the vehicle. While it flies it samples the true
pose from the mock and measures the true distance to the scene; at the end it reads the app's
flight log and writes ``summary.json``, ``truth.csv`` and the figures into the output folder.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..analysis.plots import plot_log
from ..analysis.summary import estimate_velocity_error, flying_ticks, summarize_log
from ..analysis.verdict import start_reason, verdict, void_reasons
from ..config import Settings
from ..flightlog.log import read_log
from ..teleop.zenoh_link import TeleopPublisher
from .operators import GOAL_HOLD_S, ScriptedOperator
from .processes import (
    AppProcess,
    MockPx4Process,
    SimLidarProcess,
    free_tcp_port,
    free_udp_port,
    wait_until,
)
from .scenario import Scenario, app_config, seen_from_start
from .scene import Scene

TELEOP_KEY = "companion/teleop/ground"
HOVER_SPEED_M_S = 0.15  # "came to a hover": slower than this over the last HOVER_WINDOW_S
HOVER_WINDOW_S = 3.0


def _mock_args(s: Scenario) -> list[str]:
    return [
        "--mass-kg", str(s.truth.mass_kg),
        "--hover-throttle", str(s.truth.hover_throttle),
        "--wind", *(str(w) for w in s.wind_ned_m_s),
        "--gust-std", str(s.gust_std_m_s),
        "--start", *(str(c) for c in s.start.north_east_m),
        "--start-yaw-deg", str(s.start.yaw_deg),
        *(["--estimator", "sih"] if s.truth.estimator == "sih" else []),
    ]  # fmt: skip


def _app_overrides(
    s: Scenario,
    lidar_endpoint: str,
    teleop_endpoint: str,
    out: Path,
    filt: bool,
    autopilot,
):
    """The app's configuration for the run: what the autopilot's profile needs (the odometry
    to forward, the margin its estimator's error asks: ``obstacle_speed_margin_m_s``), then
    the run's; the scenario's own ``app:`` overrides win over both."""
    base: dict = {
        **autopilot.app_overrides,
        "cbf": {"obstacle_speed_margin_m_s": autopilot.obstacle_speed_margin_m_s},
        "px4": {"takeoff_altitude_m": s.altitude_m},
        "perception": {"enabled": True, "listen": [lidar_endpoint]},
        "teleop": {"source": "zenoh", "zenoh": {"listen": [teleop_endpoint], "key": TELEOP_KEY}},
        "flight_log": {"directory": str(out), "min_free_mb": 20},
        "filter": {"enabled": filt},
    }
    return app_config(s, base)


def _start_autopilot(kind: str, scenario: Scenario, out: Path, say):
    """The mocked PX4 flying the scenario's vehicle, or PX4 SITL flying SIH's own (1 kg,
    no wind: the scenario's truth, wind and gusts are the mock's)."""
    if kind == "mock":  # its EKF on the simulated LIO, unless the scenario asks for SIH's drift
        external = scenario.truth.estimator != "sih"
        return MockPx4Process(
            out, free_udp_port(), *_mock_args(scenario), external_odometry=external
        )
    from .px4_sitl import Px4Sitl

    say(f"{scenario.name}: starting PX4 SITL (SIH; the scenario's wind and mass do not apply)")
    px4 = Px4Sitl(out / "px4")
    try:
        px4.wait_started()
    except Exception:
        px4.stop()
        raise
    return px4


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path,
    filter_enabled: bool = True,
    progress: Callable[[str], None] | None = print,
    figures: bool = True,
    autopilot: str = "mock",
) -> dict:
    out = Path(out_dir).resolve()  # the processes run in the repository, not here
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda _msg: None)
    if autopilot == "px4" and (any(scenario.start.north_east_m) or scenario.start.yaw_deg):
        scenario = seen_from_start(scenario)
        say(f"{scenario.name}: flown in the start's frame (PX4 SITL starts at its origin, north)")
    scene = Scene(scenario.scene, threads=1)
    operator = ScriptedOperator(scenario.operator, scene)
    mock = _start_autopilot(autopilot, scenario, out, say)
    mavlink_port = mock.app_port
    app = lidar = publisher = None
    start = None
    loop: dict = {}
    log_path = None
    failure: str | None = None
    truth: list[tuple[float, float, float, float, float, float, float, float]] = []
    collided_at: float | None = None
    try:
        lidar_endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        teleop_endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
        app = AppProcess(
            out,
            mavlink_port,
            _app_overrides(
                scenario,
                lidar_endpoint,
                teleop_endpoint,
                out,
                filter_enabled,
                mock,
            ),
        )
        lidar = SimLidarProcess(
            out,
            {"objects": scenario.scene, "lidar": scenario.lidar.model_dump()},
            mock.control_port,
            lidar_endpoint,
        )
        publisher = TeleopPublisher("peer", [], [teleop_endpoint], TELEOP_KEY)
        say(f"{scenario.name}: taking off (filter {'on' if filter_enabled else 'OFF'}) ...")
        wait_until(lambda: app.status()["flight_log"] is not None, 30, "the app to start")
        log_path = Path(app.status()["flight_log"])
        try:
            wait_until(lambda: app.status()["state"] == "flying", 120, "the app to fly")
            wait_until(lambda: not app.status()["climbing"], 30, "the climb to the altitude")
            wait_until(lambda: (app.status()["clouds"] or 0) > 3, 30, "LiDAR clouds to arrive")
        except AssertionError as exc:  # the run is void, and says why
            failure = f"{exc} (app state {app.status()['state']})"
            say(f"{scenario.name}: {failure}")
        if failure is None:
            app.request({"cmd": "loop_stats", "reset": True})
            start = time.monotonic()
        period = 1.0 / scenario.operator.rate_hz
        next_tick = next_report = start or 0.0
        while failure is None and (now := time.monotonic()) - start < scenario.duration_s:
            status = mock.status()
            p = np.array(status["position_ned"])
            v = np.array(status["velocity_ned"])
            d = float(scene.distance(p)[0])
            truth.append((now, *p, *v, d))
            if d < scenario.vehicle_radius_m and collided_at is None:
                collided_at = now - start
                say(f"  COLLISION at t={collided_at:.1f} s: {d:.2f} m from a surface")
            message = operator.command(now - start, p)
            if message is not None:
                publisher.put(message)
            if now >= next_report:
                next_report += 1.0
                a = app.status()
                say(
                    f"  t={now - start:5.1f}s pos=({p[0]:6.2f},{p[1]:6.2f},{p[2]:6.2f}) "
                    f"|v|={np.linalg.norm(v):4.2f} m/s dist={d:5.2f} m "
                    f"min={min(t[-1] for t in truth):5.2f} m {a['state']} {operator.phase}"
                )
            if collided_at is not None and now - start > collided_at + 1.0:
                break  # no collision physics in the mock: the rest would mean nothing
            if operator.finished_s is not None and now - start > operator.finished_s + GOAL_HOLD_S:
                break
            next_tick += period
            time.sleep(max(0.0, next_tick - time.monotonic()))
        loop = app.request({"cmd": "loop_stats"})
    finally:
        if publisher is not None:
            publisher.close()
        if lidar is not None:
            lidar.stop()
        if app is not None:
            app.stop()  # SIGTERM: Hold, then the flight log is closed
        mock.stop()
    summary = summarize_run(
        scenario, truth, log_path, start, loop, collided_at, filter_enabled,
        [] if failure is None else [failure], operator.path_report(),
    )  # fmt: skip
    summary["autopilot"] = autopilot
    write_run_files(out, summary, truth)
    if figures:
        summary["figures"] = [str(p) for p in plot_log(read_log(log_path), out, scenario.name)]
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def write_run_files(out: Path, summary: dict, truth: list[tuple]) -> None:
    """``truth.csv`` (the true path, one row a tick) and ``summary.json`` into ``out``."""
    np.savetxt(
        out / "truth.csv",
        np.array(truth).reshape(-1, 8),
        delimiter=",",
        header="t_s,north_m,east_m,down_m,v_north_m_s,v_east_m_s,v_down_m_s,distance_m",
    )
    (out / "summary.json").write_text(json.dumps(summary, indent=2))


def summarize_run(
    scenario, truth, log_path, start, loop, collided_at, filter_enabled, failures=(), path=None
) -> dict:
    """The run's summary: truth (distance, collision, hover at the end) and the flight log's
    numbers since the operator started; shared by the full and the fast mode. ``path``: a
    path operator's report (``ScriptedOperator.path_report``); its run ends at the goal."""
    t = np.array(truth)
    log = read_log(log_path)
    flight = summarize_log(log["/control"], since_s=math.inf if start is None else start)
    hover = None
    if t.size:
        recent = t[t[:, 0] >= t[-1, 0] - HOVER_WINDOW_S]
        hover_speed = float(np.linalg.norm(recent[:, 4:7], axis=1).max())
        hover = {"max_speed_last_s_m_s": hover_speed, "hovering": hover_speed < HOVER_SPEED_M_S}
    if not t.size:
        t = np.full((1, 8), np.nan)  # nothing flown: the summary says so, and the verdict
    min_distance = float(t[:, 7].min()) if t.size else math.nan
    eps_m = scenario.app.get("cbf", {}).get("eps_m", Settings().cbf.eps_m)
    # The ticks the scenario's stretch was flown on (the flight log's own clock): a run
    # held or never engaged flies few, whatever the truth shows.
    rate_hz = 1.0 / max(scenario_tick_interval(log["/control"]), 1e-3)
    duration_s = scenario.duration_s
    if path is not None and path["reached_goal"]:
        duration_s = min(duration_s, path["time_to_goal_s"] + GOAL_HOLD_S)
    void = void_reasons(
        [e for e in log.get("/events", []) if start is None or e["t_s"] >= start - 30.0],
        flight["ticks"],
        duration_s,
        rate_hz,
        collided_at is not None,
    )
    void.extend(failures)
    if start is None:
        void.append("the scenario never started")
    start_m = float(t[0, 7]) if math.isfinite(t[0, 7]) else math.inf
    if (reason := start_reason(start_m, eps_m)) is not None:
        void.append(reason)
    return {
        "scenario": scenario.name,
        "verdict": verdict(collided_at is not None, min_distance, eps_m, void, start_m),
        "void_reasons": void,
        "filter_enabled": filter_enabled,
        "collision": collided_at is not None,
        "collision_time_s": collided_at,
        "min_distance_m": min_distance,
        "start_distance_m": start_m if math.isfinite(start_m) else None,
        "estimate_velocity_error_m_s": estimate_velocity_error(
            flying_ticks(log["/control"], -math.inf if start is None else start), t
        ),
        "flown_s": float(t[-1, 0] - start) if t.size and start is not None else 0.0,
        "lidar": scenario.lidar.label,
        "vehicle_radius_m": scenario.vehicle_radius_m,
        "eps_m": eps_m,
        "final_position_ned_m": t[-1, 1:4].tolist() if t.size else None,
        "hover_at_end": hover,
        "path": path,
        **flight,
        "loop": {
            "lateness_us": loop.get("lateness_us"),
            "compute_us": loop.get("compute_us"),
            "overruns": loop.get("overruns"),
            "cpu_share": loop.get("cpu_share"),
        },
        "flight_log": str(log_path),
    }


def scenario_tick_interval(control: list[dict]) -> float:
    """The loop's mean tick interval while flying in the flight log (it ticks on PX4's
    odometry). The mean, not the median: PX4 SITL's samples come 7.8 and 12.3 ms apart in
    turn, and the median of that was 7.8 ms, which asked a 25 s run for 1.3x the ticks it
    flew and called it void. Breaks between flying stretches (over 0.1 s) are left out."""
    t = np.array([m["t_s"] for m in control if m.get("state") == "flying"])
    if t.size <= 10:
        return 0.01
    intervals = np.diff(t)
    intervals = intervals[intervals < 0.1]
    return float(intervals.mean()) if intervals.size else 0.01


def format_summary(summary: dict) -> str:
    def f(x, spec=".3f"):
        return "n/a" if x is None else format(x, spec)

    iv, ve = summary["intervention_norm"], summary["velocity_error_m_s"]
    ee = summary.get("estimate_velocity_error_m_s") or {}
    lines = [
        f"Scenario {summary['scenario']} (filter {'on' if summary['filter_enabled'] else 'OFF'}):",
        f"  verdict              {summary['verdict']}"
        + "".join(f"\n    because            {r}" for r in summary.get("void_reasons", [])),
        f"  collision            {'YES' if summary['collision'] else 'no'}",
        f"  min distance         {f(summary['min_distance_m'])} m to a surface "
        f"(eps {summary['eps_m']} m, vehicle radius {summary['vehicle_radius_m']} m)",
        f"  at the start         {f(summary.get('start_distance_m'))} m to a surface",
        f"  min h1 / h2          {f(summary['min_h1'])} / {f(summary['min_h2'])}",
        f"  min nu0 / nu1 / nu2  {f(summary['min_nu0'])} / {f(summary['min_nu1'])} / "
        f"{f(summary['min_nu2'])}",
        f"  filter intervened    {100 * summary['intervention_share']:.1f}% of ticks; "
        f"||u_safe - u_ref|| p50 {f(iv['p50'])}, p95 {f(iv['p95'])}, max {f(iv['max'])}",
        f"  tracking error       mean {f(ve['mean'])}, p95 {f(ve['p95'])} m/s from the command",
        f"  estimate's velocity  {f(ee.get('rms'))} m/s rms from the truth, p99 "
        f"{f(ee.get('p99'))}, max {f(ee.get('max'))}",
        f"  speed flown          {f(summary.get('speed_share'), '.0%')} of the commanded "
        "(along the command)",
    ]
    path = summary.get("path")
    if path:
        reached = (
            f"reached in {path['time_to_goal_s']:.1f} s, {path['time_share']:.0%} of the path's "
            "planned speed" if path["reached_goal"] else "goal NOT reached"
        )  # fmt: skip
        lines.append(
            f"  path                 {path['length_m']:.1f} m at up to {path['speed_m_s']:g} m/s "
            f"(clearance {f(path['clearance_m'], '.2f')} m, planned {path['planned_time_s']:.1f} "
            f"s): {reached}"
        )
    hover = summary.get("hover_at_end")
    if hover:
        lines.append(
            f"  at the end           max speed over the last {HOVER_WINDOW_S:g} s "
            f"{hover['max_speed_last_s_m_s']:.2f} m/s "
            f"({'hovering' if hover['hovering'] else 'moving'})"
        )
    late = (summary["loop"].get("lateness_us") or {}).get("p99")
    comp = (summary["loop"].get("compute_us") or {}).get("p99")
    lines.append(
        f"  loop                 tick lateness p99 {f(late, '.0f')} us, "
        f"compute p99 {f(comp, '.0f')} us, overruns {summary['loop'].get('overruns')}"
    )
    lines.append(f"  flight log           {summary['flight_log']}")
    for fig in summary.get("figures", []):
        lines.append(f"  figure               {fig}")
    return "\n".join(lines)
