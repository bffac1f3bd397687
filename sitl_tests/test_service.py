"""The systemd side, against a real NOTIFY_SOCKET: READY only once PX4 is up, STATUS lines,
a watchdog fed by the control loop (and starved by a stalled one), STOPPING on SIGTERM."""

from __future__ import annotations

import itertools
import socket
import threading
import time

import pytest

from .harness import AppProcess, MockPx4Process, wait_until


class NotifySocket:
    """What systemd's end of the notify protocol receives, with arrival times."""

    def __init__(self, path) -> None:
        self.path = str(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.1)
        self.messages: list[tuple[float, str]] = []
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            for line in data.decode().splitlines():
                self.messages.append((time.monotonic(), line))

    def lines(self, prefix: str) -> list[tuple[float, str]]:
        return [(t, m) for t, m in list(self.messages) if m.startswith(prefix)]

    def close(self) -> None:
        self._stop = True
        self._thread.join(1)
        self.sock.close()


@pytest.fixture
def notify(tmp_path):
    sock = NotifySocket(tmp_path / "notify.sock")
    yield sock
    sock.close()


def test_ready_status_watchdog_and_stopping(tmp_path, mavlink_port, notify) -> None:
    env = {"NOTIFY_SOCKET": notify.path, "WATCHDOG_USEC": "1000000"}
    app = AppProcess(tmp_path, mavlink_port, {"operator": {"allow_fault_injection": True}}, env)
    mock = None
    try:
        # No PX4 yet: not ready, says why, and the watchdog is fed while it waits.
        wait_until(lambda: notify.lines("STATUS=waiting for PX4"), 20, "STATUS waiting for PX4")
        time.sleep(1.5)
        assert not notify.lines("READY=1")
        assert len(notify.lines("WATCHDOG=1")) >= 3

        mock = MockPx4Process(tmp_path, mavlink_port)
        wait_until(lambda: notify.lines("READY=1"), 30, "READY=1 once PX4 is up")
        wait_until(lambda: notify.lines("STATUS=armed, in Offboard"), 60, "STATUS in Offboard")
        # Fed by finished ticks: at most every WatchdogSec / 4, and steadily.
        t0 = time.monotonic()
        time.sleep(2.0)
        pings = [t for t, _ in notify.lines("WATCHDOG=1") if t > t0]
        assert 6 <= len(pings) <= 10, pings

        # A stalled loop stops feeding it: systemd would kill and restart the service.
        before = time.monotonic()
        app.request({"cmd": "inject_stall", "seconds": 1.5})
        time.sleep(3.0)
        pings = [t for t, _ in notify.lines("WATCHDOG=1") if t > before - 1.0]
        gaps = [b - a for a, b in itertools.pairwise(pings)]
        detail = f"pings {[round(t - before, 2) for t in pings]}\n{app.log()[-3000:]}"
        assert max(gaps, default=0.0) > 1.2, detail  # WatchdogSec (1 s) would have expired
        wait_until(lambda: notify.lines("STATUS=holding"), 5, "STATUS holding after the stall")

        app.stop()  # SIGTERM
        assert notify.lines("STOPPING=1")
        assert mock.status()["mode"] == "AUTO.LOITER"  # PX4 holds (the stall commanded it)
    finally:
        app.stop()
        if mock is not None:
            mock.stop()


def test_sigkill_mid_flight_leaves_a_readable_log_and_the_restart_does_not_engage(
    tmp_path, mavlink_port, mock_px4, start_app
) -> None:
    """What systemd's Restart=on-failure would do after a crash: the log of the killed
    process reads up to its last second, PX4 holds, and the new process keeps its hands off."""
    import signal

    from companion.flightlog.log import read_log

    logs = tmp_path / "flights"
    app = start_app({"flight_log": {"directory": str(logs)}})
    wait_until(lambda: app.status()["state"] == "flying", 60, "the app to fly")
    time.sleep(3.0)
    app.signal(signal.SIGKILL)
    app.wait(5)
    wait_until(lambda: mock_px4.status()["mode"] == "AUTO.LOITER", 3, "PX4's offboard-loss Hold")
    [killed] = list(logs.glob("*.mcap"))
    control = read_log(killed)["/control"]
    flying = [m for m in control if m["state"] == "flying"]
    assert len(flying) > 150  # at 100 Hz, at least the 3 s before the kill less the last 1 s

    restarted = start_app({"flight_log": {"directory": str(logs)}})  # the same config: auto
    wait_until(lambda: restarted.status()["state"] == "yielded", 30, "the restart to yield")
    time.sleep(3.0)
    assert mock_px4.status()["mode"] == "AUTO.LOITER"  # never Offboard again by itself
    assert restarted.status()["state"] == "yielded"
    assert "vehicle already armed/in air" in restarted.log()


def test_ready_waits_for_perception_too(tmp_path, mavlink_port, mock_px4, notify) -> None:
    from companion.sim.processes import SimLidarProcess, free_tcp_port

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    env = {"NOTIFY_SOCKET": notify.path, "WATCHDOG_USEC": "2000000"}
    app = AppProcess(
        tmp_path, mavlink_port, {"perception": {"enabled": True, "listen": [endpoint]}}, env
    )
    lidar = None
    try:
        wait_until(
            lambda: (
                notify.lines("STATUS=PX4 connected")
                or any("waiting for the first cloud" in m for _, m in notify.lines("STATUS="))
            ),
            30,
            "PX4 connected, perception not yet",
        )
        time.sleep(2.0)
        assert not notify.lines("READY=1")  # PX4 is up, perception is not
        assert any(
            "perception: waiting for the first cloud" in m for _, m in notify.lines("STATUS=")
        )
        wall = {"objects": [{"type": "plane", "z": 0.0, "size": 40}]}
        lidar = SimLidarProcess(tmp_path / "lidar", wall, mock_px4.control_port, endpoint)
        wait_until(lambda: notify.lines("READY=1"), 30, "READY=1 once clouds are mapped")
    finally:
        if lidar is not None:
            lidar.stop()
        app.stop()
