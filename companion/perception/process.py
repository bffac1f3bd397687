"""Perception in a process of its own, beside the control loop.

In one CPython process a map thread would hold the GIL through Open3D and CDR calls for
milliseconds at a time, and the 100 Hz loop would wait for it (measured: tick lateness p99
2.7 ms with clouds streaming, against 0.14 ms without). So the Zenoh subscriber, the decoder
and the voxel map run in a child process; the app sends it poses and gets back the nearest
obstacle points with their stamp, and swaps them in as an immutable ObstacleSet. The loop
never waits for the map, physically as well as logically.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import queue
import threading
import time
from collections.abc import Callable

import numpy as np

from ..core.obstacles import ObstacleSet
from .settings import PerceptionSettings

log = logging.getLogger("companion.perception")
RESET_MAP = "reset_map"  # on the pose queue, with the jump (or None): an estimator reset


CPU_POLICIES = {"idle": os.SCHED_IDLE, "batch": os.SCHED_BATCH, "normal": os.SCHED_OTHER}


def _set_cpu_policy(name: str) -> None:
    """The map's share of the CPU, set before Zenoh starts its threads (they inherit it).

    "batch" (the default): SCHED_BATCH at nice 0, a fair share of a busy machine, but a batch
    task does not preempt the waking control loop. "idle": only CPU that nothing else wants;
    a waking normal task preempts it at once (ticks 0.27 ms late p99 on 2 shared cores, where
    nice 5 gave 2.6 ms), but any busy process starves it: with two processes spinning beside
    the app the map never kept up, perception went stale and the vehicle braked to a hover
    for good. On the vehicle the loop runs SCHED_FIFO (config/orin.yaml) and preempts the map
    whatever its policy.
    """
    try:
        os.sched_setscheduler(0, CPU_POLICIES[name], os.sched_param(0))
    except OSError as exc:
        log.warning("event=perception_cpu_policy_unavailable policy=%s error=%s", name, exc)
    if name == "idle":
        with contextlib.suppress(OSError):
            os.nice(5)


def _child(settings: PerceptionSettings, poses: mp.Queue, results, frame: int = 0) -> None:
    """The child: Zenoh in, map, nearest points out (as plain arrays over the pipe).
    ``frame``: the estimator resets the app has followed before this child started."""
    from ..native_threads import limit_native_threads

    # One core for the map: Open3D's thread pool would otherwise spread over every core,
    # including the one the control loop runs on. (numpy is loaded by now; the CLI limits
    # OpenBLAS for the whole process tree before it is.)
    limit_native_threads()
    _set_cpu_policy(settings.cpu_policy)
    import zenoh

    from ..edges.zenoh_session import zenoh_config
    from .build import build_worker

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s %(message)s")
    s = settings
    session = zenoh.open(zenoh_config(s.zenoh_mode, s.listen, s.connect, s.zenoh_config_file))
    latest_position: list[np.ndarray | None] = [None]

    def publish(obstacles: ObstacleSet) -> None:
        results.send(("obstacles", obstacles.points_ned, worker.published_generation,
                      worker.stats.clouds + 1,
                      worker.stats.rejected))  # fmt: skip

    def publish_cloud(points: np.ndarray, stamp_s: float) -> None:
        results.send(("cloud", points, stamp_s, 0))

    worker = build_worker(
        s, session, publish, lambda: latest_position[0],
        cloud_sink=publish_cloud if s.log_clouds else None,
    )  # fmt: skip

    worker.map_generation = worker.published_generation = frame

    def take_poses() -> None:
        while True:
            item = poses.get()
            if item is None:
                worker.stop()
                return
            if item[0] == RESET_MAP:
                try:
                    worker.reset_map(item[1])
                except Exception:  # the map cannot be moved: it is dropped, never left behind
                    log.exception("event=map_shift_failed action='map dropped'")
                    worker.reset_map(None)
                continue
            stamp, position, R = item
            latest_position[0] = position
            worker.add_pose(stamp, position, R)

    def take_poses_or_die() -> None:
        # Without this thread no scan finds a pose again: the child would live on, blind,
        # and the vehicle stay braked for good. Dead, it is started again (PerceptionProcess).
        try:
            take_poses()
        except BaseException:
            log.exception("event=perception_pose_thread_died action='child exits'")
            os._exit(3)

    threading.Thread(target=take_poses_or_die, daemon=True).start()
    worker.start()
    worker.thread.join()
    session.close()


class PerceptionProcess:
    """The child and its pipes, seen from the app. A child that dies (a crash in a native
    library, the OOM killer) is started again, at most ``MAX_RESTARTS`` times in
    ``RESTART_WINDOW_S``: meanwhile perception is stale and the vehicle brakes to a hover;
    the new child maps from scratch, in the frame the app is in. Beyond that budget it stays
    down (``event=perception_failed``), and the vehicle stays braked, the operator ignored."""

    MAX_RESTARTS = 3
    RESTART_WINDOW_S = 60.0
    RESTART_DELAY_S = 1.0

    def __init__(
        self,
        settings: PerceptionSettings,
        publish: Callable[[ObstacleSet, int], None],  # a set, and the frame it is in
        publish_cloud: Callable[[np.ndarray, float], None] | None = None,
    ):
        self._settings = settings
        self._ctx = mp.get_context("spawn")  # no fork of a process with MAVSDK threads
        self._publish = publish
        self._pending_resets: list[np.ndarray | None] = []
        self._frame = 0  # estimator resets followed (reset_map calls)
        self._lock = threading.Lock()
        self._publish_cloud = publish_cloud
        self.clouds = 0
        self.rejected = 0
        self.restarts: list[float] = []  # monotonic times of the restarts
        self.failed = False
        self._counted = (0, 0)  # clouds and rejections of children gone before
        self._stop = False
        self._spawn()

    def _spawn(self) -> None:
        old = getattr(self, "_poses", None)
        self._poses: mp.Queue = self._ctx.Queue(maxsize=1000)
        if old is not None:  # a dead child's queue: never wait at exit for what it holds
            old.cancel_join_thread()
        receive, send = self._ctx.Pipe(duplex=False)
        self._receive = receive
        self._process = self._ctx.Process(
            target=_child,
            args=(self._settings, self._poses, send, self._frame),
            name="perception",
            daemon=True,
        )

    def start(self) -> None:
        self._process.start()
        threading.Thread(target=self._receive_results, name="perception-rx", daemon=True).start()

    def alive(self) -> bool:
        return self._process.is_alive()

    def reset_map(self, jump_ned: np.ndarray | None) -> None:
        """An estimator reset: the child moves its map by ``jump_ned`` (None: drops it;
        PerceptionWorker.reset_map). Never blocks the tick. A queue full of poses (the child
        far behind) holds the reset back, loudly, and no pose goes before it: until it is
        through, the child's sets are of the old frame, and the app refuses them
        (obstacle_source.py), so the vehicle brakes on stale perception rather than fly on
        a map in the wrong place."""
        with self._lock:  # the frame and its pending reset together (a restart reads both)
            self._frame += 1
            self._pending_resets.append(None if jump_ned is None else np.asarray(jump_ned).copy())
        if not self._send_pending_resets():
            log.error("event=map_reset_delayed reason='pose queue full'")

    def _send_pending_resets(self) -> bool:
        with self._lock:
            while self._pending_resets:
                try:
                    self._poses.put_nowait((RESET_MAP, self._pending_resets[0]))
                except queue.Full:
                    return False
                self._pending_resets.pop(0)
            return True

    def add_pose(self, stamp_s: float, position_ned: np.ndarray, R: np.ndarray) -> None:
        if not self._send_pending_resets():
            return  # a pose of the new frame must not reach the child before its reset
        # Full means the child is behind; it only needs recent poses, so drop this one.
        with contextlib.suppress(queue.Full):
            self._poses.put_nowait((stamp_s, position_ned, R))

    def _receive_results(self) -> None:
        while not self._stop:
            try:
                if not self._receive.poll(0.5):
                    if not self._process.is_alive():
                        self._child_gone(f"exit code {self._process.exitcode}")
                    continue
                message = self._receive.recv()
            except (EOFError, OSError):
                self._child_gone("its pipe closed")
                continue
            if message[0] == "cloud":  # ("cloud", points, scan stamp, 0)
                if self._publish_cloud is not None:
                    self._publish_cloud(message[1], message[2])
                continue
            # ("obstacles", points, the resets its map followed, counts)
            _, points, frame, clouds, rejected = message
            self.clouds, self.rejected = self._counted[0] + clouds, self._counted[1] + rejected
            self._publish(ObstacleSet.from_points(points, stamp_s=time.monotonic()), frame)

    def _child_gone(self, why: str) -> None:
        """The child died: start another (this thread, never the tick), within the budget."""
        if self._stop:
            return
        self._process.join(timeout=1.0)
        exit_code = self._process.exitcode
        log.error("event=perception_process_gone reason=%r exit_code=%s", why, exit_code)
        now = time.monotonic()
        self.restarts = [t for t in self.restarts if now - t < self.RESTART_WINDOW_S]
        if len(self.restarts) >= self.MAX_RESTARTS:
            self.failed = True
            self._stop = True
            log.error(
                "event=perception_failed reason='%d restarts in %g s' action=brake_to_hover",
                len(self.restarts), self.RESTART_WINDOW_S,
            )  # fmt: skip
            return
        time.sleep(self.RESTART_DELAY_S)  # a child that dies at once does not spin
        if self._stop:
            return
        self.restarts.append(time.monotonic())
        self._counted = (self.clouds, self.rejected)
        with self._lock:
            self._pending_resets.clear()  # the new child's map starts in the current frame
            self._spawn()
        self._process.start()
        log.warning(
            "event=perception_restarted restarts_in_window=%d frame=%d",
            len(self.restarts), self._frame,
        )  # fmt: skip

    def stop(self) -> None:
        self._stop = True
        with contextlib.suppress(queue.Full, OSError, ValueError):
            self._poses.put_nowait(None)
        self._process.join(timeout=2.0)
        if self._process.is_alive():
            self._process.kill()
