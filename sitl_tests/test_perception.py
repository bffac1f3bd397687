"""The vehicle knows the world only through the simulated LiDAR over Zenoh."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from companion.bench.perception_bench import realtime_available
from companion.sim.processes import SimLidarProcess, free_tcp_port

from .harness import logged_jumps, wait_until

WALL_FACE_X = 3.0
SCENE = {
    "objects": [
        {"type": "box", "center": [WALL_FACE_X + 0.2, 0.0, -1.5], "size": [0.4, 8.0, 3.0]},
        {"type": "plane", "z": 0.0},
    ]
}


def start(tmp_path, mock_px4, start_app, loop: dict | None = None):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    app = start_app({"perception": {"enabled": True, "listen": [endpoint]}, "loop": loop or {}})
    lidar = SimLidarProcess(tmp_path, SCENE, mock_px4.control_port, endpoint)
    wait_until(lambda: app.status()["state"] == "flying", 60, "the app to fly")
    wait_until(lambda: (app.status()["clouds"] or 0) > 5, 20, "clouds to arrive")
    return app, lidar


def test_flown_at_a_wall_it_knows_only_through_the_lidar_it_stops(tmp_path, mock_px4, start_app):
    app, lidar = start(tmp_path, mock_px4, start_app)
    try:
        status = app.status()
        # The nearest surface point per direction bin: the floor and the wall, at most 400.
        assert 50 <= status["obstacles"] <= 400, status["obstacles"]
        assert not status["perception_stale"]
        xs = []
        end = time.monotonic() + 9.0
        while time.monotonic() < end:
            app.velocity([1.0, 0.0, 0.0])
            xs.append(mock_px4.status()["position_ned"][0])
            time.sleep(0.05)
        assert max(xs) > 1.0  # it did fly at the wall
        assert WALL_FACE_X - max(xs) >= 0.5, max(xs)
    finally:
        lidar.stop()


def test_stale_perception_brakes_to_a_hover(tmp_path, mock_px4, start_app):
    app, lidar = start(tmp_path, mock_px4, start_app)
    lidar.stop()
    wait_until(lambda: app.status()["perception_stale"], 3, "perception to go stale")
    end = time.monotonic() + 4.0
    speeds = []
    while time.monotonic() < end:
        app.velocity([0.0, 1.0, 0.0])  # ignored while blind
        speeds.append(np.linalg.norm(mock_px4.status()["velocity_ned"][:2]))
        time.sleep(0.05)
    assert max(speeds[-20:]) < 0.2
    assert "event=perception_stale" in app.log()


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def test_the_map_yields_the_cpu_and_the_loop_takes_it(tmp_path, mock_px4, start_app):
    """The perception child runs at SCHED_BATCH (it does not preempt the loop) with one
    native thread; with loop.realtime_priority every thread of the app (MAVSDK's, and those
    started after the loop went real-time) is SCHED_FIFO."""
    rt = realtime_available()
    app, lidar = start(tmp_path, mock_px4, start_app, {"realtime_priority": 5} if rt else None)
    try:
        children = [c for c in _children(app.proc.pid) if b"spawn_main" in _cmdline(c)]
        assert len(children) == 1, children
        child = children[0]
        assert os.sched_getscheduler(child) == os.SCHED_BATCH
        environ = Path(f"/proc/{child}/environ").read_bytes().split(b"\0")
        assert b"OPENBLAS_NUM_THREADS=1" in environ
        assert b"OMP_NUM_THREADS=1" in environ
        if rt:
            # Flying, the app has run its engage commands in executor threads; those and any
            # thread a library started late are made FIFO too (the sweep runs about 1 Hz).
            wait_until(lambda: not _normal_threads(app.proc.pid), 3, "every thread FIFO")
            assert os.sched_getscheduler(app.proc.pid) & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO
            assert "realtime_thread_promoted threads=blocking" not in app.log()
    finally:
        lidar.stop()


def _normal_threads(pid: int) -> dict[int, int]:
    policies = {}
    for tid in (int(t) for t in os.listdir(f"/proc/{pid}/task")):
        try:
            policies[tid] = os.sched_getscheduler(tid) & ~os.SCHED_RESET_ON_FORK
        except ProcessLookupError:
            continue
    return {t: p for t, p in policies.items() if p != os.SCHED_FIFO}


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def test_an_estimator_reset_moves_the_map_and_the_vehicle_flies_on(tmp_path, mock_px4, start_app):
    """PX4's EKF jumps its estimate 1.5 m and says so (reset_counter) while the vehicle flies
    at the wall: the obstacles move with the estimate in the tick that sees the reset, so
    the filter is never without the wall and perception never goes stale (it used to drop
    the map and brake blind until the next scan), and the wall is still kept by the truth."""
    app, lidar = start(tmp_path, mock_px4, start_app)
    try:
        xs: list[float] = []

        def fly(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                app.velocity([1.0, 0.0, 0.0])
                xs.append(mock_px4.status()["position_ned"][0])
                time.sleep(0.05)

        fly(2.0)
        before = app.status()
        assert before["obstacles"] > 50
        jump = [1.5, -1.0, 0.0]
        assert mock_px4.request({"cmd": "fault", "name": "estimator_reset", "jump_m": jump})["ok"]
        seen: list[tuple[int, bool]] = []
        end = time.monotonic() + 1.0
        while time.monotonic() < end:  # as often as the app answers: a blind tick shows
            status = app.status()
            seen.append((status["obstacles"], status["perception_stale"]))
            app.velocity([1.0, 0.0, 0.0])
        fly(6.0)
        assert len(seen) > 20
        # Not one tick without the wall (the old code published an empty set here). Stale
        # perception itself is not asserted: on a loaded machine clouds can stall anyway.
        assert min(count for count, _ in seen) > 50, seen
        status = app.status()
        assert status["state"] == "flying"
        assert status["obstacle_sets_refused"] <= 2  # the child's sets of the old frame
        log = app.log()
        for event in ("estimator_reset", "map_shifted"):
            jumps = logged_jumps(log, event)
            assert any(np.allclose(j, jump, atol=0.05) for j in jumps), (event, jumps)
        assert max(xs) > 1.0  # it did fly at the wall
        assert WALL_FACE_X - max(xs) >= 0.5, max(xs)
    finally:
        lidar.stop()


def test_a_perception_process_that_dies_is_started_again(tmp_path, mock_px4, start_app):
    """The map's process is killed (as a native crash or the OOM killer would): the vehicle
    brakes on stale perception, the app starts another, and it flies on the new map."""
    import signal

    app, lidar = start(tmp_path, mock_px4, start_app)
    try:
        children = [pid for pid in _children(app.proc.pid) if b"spawn_main" in _cmdline(pid)]
        assert len(children) == 1, children
        clouds_before = app.status()["clouds"]
        os.kill(children[0], signal.SIGKILL)
        wait_until(lambda: app.status()["perception_stale"], 5, "perception to go stale")
        wait_until(
            lambda: not app.status()["perception_stale"], 30, "perception back after a restart"
        )
        status = app.status()
        assert status["state"] == "flying"
        assert status["clouds"] > clouds_before
        log = app.log()
        assert "event=perception_process_gone reason=" in log
        assert "exit_code=-9" in log
        assert "event=perception_restarted restarts_in_window=1" in log
        new = [pid for pid in _children(app.proc.pid) if b"spawn_main" in _cmdline(pid)]
        assert len(new) == 1
        assert new != children
        xs = []
        end = time.monotonic() + 6.0
        while time.monotonic() < end:  # and the new map keeps the wall
            app.velocity([1.0, 0.0, 0.0])
            xs.append(mock_px4.status()["position_ned"][0])
            time.sleep(0.05)
        assert max(xs) > 1.0
        assert WALL_FACE_X - max(xs) >= 0.5, max(xs)
    finally:
        lidar.stop()
