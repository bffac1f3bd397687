"""``companion bench loop``: the real app against the mocked PX4, over real MAVLink/UDP.

For each loop rate (100 and 250 Hz by default) it starts a mock PX4 and the app (auto engage,
a wall of static obstacles in view so that the filter works every tick), lets it fly in
Offboard, then measures for a fixed window:
  - latency: odometry leaving the mock -> the setpoint computed from it arriving at the mock,
  - period error of the setpoints on the wire (at the mock) and tick lateness (at the app),
  - compute per tick and the app's CPU share of one core.
MAVSDK's own 20 Hz resends of the last setpoint are recognised (bit-identical) and left out.
It also times the two MAVSDK call paths for a setpoint (direct plugin call vs the asyncio
wrapper, which hops through a thread pool) against a mock of its own.
"""

from __future__ import annotations

import asyncio
import tempfile
import time
from pathlib import Path

import numpy as np

from ..sim.processes import (
    AppProcess,
    MockPx4Process,
    SimLidarProcess,
    free_tcp_port,
    free_udp_port,
    wait_until,
)
from .common import machine_info, publish

CLOUD_SCENE = {
    "objects": [
        {"type": "box", "center": [2.7, 0.0, -1.5], "size": [0.4, 4.0, 3.0]},
        {"type": "plane", "z": 0.0},
    ]
}
TARGETS = {"latency_p99_ms": 2.0, "period_error_p99_ms": 1.0, "cpu_share_100hz": 0.25}


def _wall() -> list[list[float]]:
    ys, zs = np.meshgrid(np.arange(-2.0, 2.01, 0.2), np.arange(-3.0, 0.01, 0.2))
    return np.column_stack((np.full(ys.size, 2.5), ys.ravel(), zs.ravel())).tolist()


def measure_rate(
    rate_hz: float,
    seconds: float,
    tmp: Path,
    phase_lock_offset_s: float | None = 0.0003,
    realtime_priority: int | None = None,
    with_clouds: bool = False,
    logging: str = "none",
) -> dict:
    """``logging``: "none", "log" (the flight log, Foxglove's messages in it) or "live" (the
    log also served to a Foxglove client subscribed to every channel)."""
    port = free_udp_port()
    # A real estimator's output is never bit-identical twice; without noise the hovering mock
    # settles to an exact equilibrium and real ticks would look like MAVSDK resends.
    # With the app at SCHED_FIFO the mock gets it too, one step below: PX4 has a processor of
    # its own, and on shared cores the rig must not measure the mock's starvation.
    rt = (
        ()
        if realtime_priority is None
        else ("--realtime-priority", str(max(1, realtime_priority - 1)))
    )
    mock = MockPx4Process(tmp, port, "--odometry-noise-m", "0.002", *rt)
    app = lidar = None
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    overrides: dict = {
        "loop": {
            "rate_hz": rate_hz,
            "phase_lock_offset_s": phase_lock_offset_s,
            "realtime_priority": realtime_priority,
        },
        "px4": {"odometry_rate_hz": rate_hz},
        "obstacles": {"static_points_ned": _wall()},
    }
    if with_clouds:
        overrides["perception"] = {"enabled": True, "listen": [endpoint]}
    live_port = free_tcp_port()
    if logging in ("log", "live"):
        overrides["flight_log"] = {"directory": str(tmp / "log"), "min_free_mb": 20}
    if logging == "live":
        overrides["foxglove_live"] = {"enabled": True, "port": live_port}
    viewer = None
    try:
        app = AppProcess(tmp, port, overrides)
        if with_clouds:
            lidar = SimLidarProcess(tmp, CLOUD_SCENE, mock.control_port, endpoint)
        wait_until(lambda: app.status()["state"] == "flying", 60, "the app to fly")
        if with_clouds:
            wait_until(lambda: (app.status()["clouds"] or 0) > 5, 30, "clouds to arrive")
        if logging == "live":
            from .foxglove_client import FoxgloveSubscriber

            viewer = FoxgloveSubscriber(f"ws://127.0.0.1:{live_port}", keep=0)
            wait_until(lambda: viewer.received.counts.get("/tf", 0) > 10, 20, "live messages")
        time.sleep(1.0)
        live_before = 0 if viewer is None else sum(viewer.received.counts.values())
        mock.request({"cmd": "latency", "reset": True})
        app.request({"cmd": "loop_stats", "reset": True})
        time.sleep(seconds)
        wire = mock.request({"cmd": "latency", "period_s": 1.0 / rate_hz})
        loop = app.request({"cmd": "loop_stats"})
        status = app.status()
        live_messages = 0 if viewer is None else sum(viewer.received.counts.values()) - live_before
        return {
            "logging": logging,
            "live_messages_per_s": live_messages / seconds,
            "rate_hz": rate_hz,
            "seconds": seconds,
            "latency_ms": wire["latency_ms"],
            "period_error_ms": wire["period_error_ms"],
            "mavsdk_resends": wire["resends"],
            "compute_us": loop["compute_us"],
            "lateness_us": loop["lateness_us"],
            "cpu_share": loop["cpu_share"],
            "overruns": loop["overruns"],
            "skipped": loop["skipped"],
            "ticks": loop["ticks"],
            "filter_active": status["filter_active"],
            "late_ticks": loop.get("late_ticks", []),
            "with_clouds": with_clouds,
            "clouds": status.get("clouds"),
        }
    finally:
        if viewer is not None:
            viewer.close()
        if lidar is not None:
            lidar.stop()
        if app is not None:
            app.stop()
        mock.stop()


def measure_call_paths(calls: int, tmp: Path) -> dict:
    """Direct ``Offboard.set_attitude_rate`` vs ``OffboardAsync.set_attitude_rate``."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.offboard.offboard import OffboardAsync
    from mavsdk.asyncio.system import System as AsyncSystem
    from mavsdk.plugins.offboard.offboard import AttitudeRate, Offboard

    port = free_udp_port()
    mock = MockPx4Process(tmp, port)
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
    try:
        m.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = m.first_autopilot(10.0)
        if system is None:
            raise RuntimeError("no autopilot for the call-path benchmark")
        direct = Offboard(system)
        wrapped = OffboardAsync(AsyncSystem(system))
        setpoint = AttitudeRate(0.0, 0.0, 0.0, 0.5)

        def time_direct() -> list[float]:
            out = []
            for _ in range(calls):
                t0 = time.perf_counter_ns()
                direct.set_attitude_rate(setpoint)
                out.append((time.perf_counter_ns() - t0) / 1e3)
            return out

        async def time_async() -> list[float]:
            out = []
            for _ in range(calls):
                t0 = time.perf_counter_ns()
                await wrapped.set_attitude_rate(setpoint)
                out.append((time.perf_counter_ns() - t0) / 1e3)
            return out

        d, a = [], []
        for _ in range(5):  # interleaved rounds share the machine's noise
            d += time_direct()[: calls // 5]
            a += asyncio.run(time_async())[: calls // 5]
        return {
            "direct_us": {"p50": float(np.median(d)), "p99": float(np.percentile(d, 99))},
            "asyncio_us": {"p50": float(np.median(a)), "p99": float(np.percentile(a, 99))},
            "ratio_p50": float(np.median(a) / np.median(d)),
        }
    finally:
        m.destroy()
        mock.stop()


def _logging_column(r: dict, foxglove: bool) -> str:
    logging = r.get("logging", "none")
    if not foxglove:
        return ""
    if logging == "live":
        return f" | live ({r['live_messages_per_s']:.0f} msg/s to the viewer)"
    return f" | {logging}"


def format_report(result: dict) -> str:
    lines = [
        "Control loop against the mocked PX4 (real MAVLink over UDP):",
        f"{'rate':>6} | {'latency ms p50/p99':>19} | {'period err ms p50/p99':>22} | "
        f"{'lateness us p50/p99':>20} | {'compute us p50/p99':>19} | {'CPU':>6} | overruns"
        + (" | flight log" if result.get("foxglove") else ""),
    ]
    for r in result["rates"]:
        lat, per = r["latency_ms"], r["period_error_ms"]
        late, comp = r["lateness_us"], r["compute_us"]
        tag = "+L" if r.get("with_clouds") else "  "
        lines.append(
            f"{r['rate_hz']:>4.0f}Hz{tag} | {lat['p50']:>8.2f} /{lat['p99']:>8.2f} | "
            f"{per['p50']:>10.2f} /{per['p99']:>9.2f} | {late['p50']:>8.0f} /{late['p99']:>9.0f} | "
            f"{comp['p50']:>8.0f} /{comp['p99']:>8.0f} | {100 * r['cpu_share']:>5.1f}% | "
            f"{r['overruns']}" + _logging_column(r, bool(result.get("foxglove")))
        )
    cp = result.get("call_paths")
    if cp:
        lines += [
            "",
            "Setpoint call path (per call): direct plugin "
            f"{cp['direct_us']['p50']:.1f} us (p99 {cp['direct_us']['p99']:.1f}), asyncio "
            f"wrapper {cp['asyncio_us']['p50']:.1f} us (p99 {cp['asyncio_us']['p99']:.1f}): "
            f"{cp['ratio_p50']:.1f}x; the loop uses the direct call.",
        ]
    lines += ["", "Targets:"]
    for r in result["rates"]:
        lat_ok = r["latency_ms"]["p99"] <= TARGETS["latency_p99_ms"]
        per_ok = r["period_error_ms"]["p99"] <= TARGETS["period_error_p99_ms"]
        lines.append(
            f"  {r['rate_hz']:.0f} Hz: latency p99 {r['latency_ms']['p99']:.2f} ms <= 2 ms: "
            f"{'met' if lat_ok else 'MISSED'}; period error p99 "
            f"{r['period_error_ms']['p99']:.2f} ms <= 1 ms: {'met' if per_ok else 'MISSED'}"
        )
        if r["rate_hz"] == 100:
            ok = r["cpu_share"] <= TARGETS["cpu_share_100hz"]
            lines.append(
                f"  100 Hz: CPU {100 * r['cpu_share']:.1f}% of one core <= 25%: "
                f"{'met' if ok else 'MISSED'}"
            )
    return "\n".join(lines)


def main(
    rates: tuple[float, ...],
    seconds: float,
    json_path: Path | None,
    phase_lock_offset_s: float | None = 0.0003,
    realtime_priority: int | None = None,
    with_clouds: bool = False,
    foxglove: bool = False,
) -> dict:
    print(f"companion bench loop: rates {rates} Hz, {seconds:g} s each")
    ways = ("none", "log", "live") if foxglove else ("none",)
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        result = {
            "rates": [],
            "call_paths": None,
            "phase_lock_offset_s": phase_lock_offset_s,
            "realtime_priority": realtime_priority,
            "foxglove": foxglove,
        }
        for rate in rates:
            for way in ways:
                sub = tmp / f"rate{rate:g}-{way}"
                sub.mkdir()
                print(f"  flying at {rate:g} Hz (flight log: {way}) ...", flush=True)
                args = (phase_lock_offset_s, realtime_priority, with_clouds, way)
                result["rates"].append(measure_rate(rate, seconds, sub, *args))
        sub = tmp / "calls"
        sub.mkdir()
        result["call_paths"] = measure_call_paths(2000, sub)
    result["machine"] = machine_info()
    publish(format_report(result), result, json_path)
    return result
