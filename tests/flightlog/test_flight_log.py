from __future__ import annotations

import subprocess
import sys
import textwrap

from companion.flightlog.log import FlightLog, read_log


def test_round_trip_with_infinities_as_null(tmp_path) -> None:
    log = FlightLog(tmp_path)
    for i in range(250):
        log.put("/control", i * 0.01, {"t_s": i * 0.01, "h1": float("inf") if i == 0 else 0.5})
    log.put("/obstacles", 1.0, {"t_s": 1.0, "points_ned_m": [[1.0, 2.0, -1.0]]})
    log.event(2.0, "state", old="a", new="b")
    log.close()
    data = read_log(log.path)
    assert len(data["/control"]) == 250
    assert data["/control"][0]["h1"] is None
    assert data["/control"][1]["h1"] == 0.5
    assert data["/obstacles"][0]["points_ned_m"] == [[1.0, 2.0, -1.0]]
    assert data["/events"] == [{"t_s": 2.0, "event": "state", "detail": {"old": "a", "new": "b"}}]
    assert log.dropped == 0


def test_a_full_queue_drops_and_counts_instead_of_blocking(tmp_path) -> None:
    log = FlightLog(tmp_path, max_queue=4)
    for i in range(5000):
        log.put("/control", i * 0.01, {"t_s": i * 0.01})
    log.close()
    assert log.dropped > 0
    assert len(read_log(log.path)["/control"]) == 5000 - log.dropped


def test_sigkill_leaves_a_log_readable_up_to_the_last_second(tmp_path) -> None:
    script = textwrap.dedent(
        f"""
        import os, time
        from companion.flightlog.log import FlightLog
        log = FlightLog({str(tmp_path)!r})
        t0 = time.monotonic()
        i = 0
        while time.monotonic() - t0 < 2.6:
            log.put("/control", i * 0.01, {{"t_s": i * 0.01, "i": i}})
            i += 1
            time.sleep(0.01)
        print(i, flush=True)
        os.kill(os.getpid(), 9)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert proc.returncode == -9
    written = int(proc.stdout.strip())
    (path,) = tmp_path.glob("*.mcap")
    messages = read_log(path)["/control"]
    # flushed at least every second: at most the last ~1 s (100 ticks) is lost
    assert len(messages) >= written - 110, (len(messages), written)
    assert [m["i"] for m in messages] == list(range(len(messages)))


def _control(i: int) -> dict:
    return {"t_s": float(i), "state": "flying", "u_ref": [0.0, 0.0, 0.0, float(i)]}


def test_a_full_file_is_finished_and_the_next_one_begun(tmp_path) -> None:
    import time

    flight_log = FlightLog(tmp_path, max_file_bytes=20_000, min_free_bytes=0)
    for i in range(6):
        for j in range(300):
            flight_log.put("/control", i + j * 1e-3, _control(j))
        time.sleep(1.1)  # the writer checks the size when it flushes, once a second
    flight_log.close()
    assert len(flight_log.paths) >= 2
    assert flight_log.paths[1].name.endswith("-001.mcap")
    counts = [len(read_log(p)["/control"]) for p in flight_log.paths]
    assert sum(counts) == 1800  # nothing lost across the files
    assert all(c > 0 for c in counts[:-1])  # the last may have been begun just before close


def test_low_disk_stops_logging_says_so_and_keeps_what_was_written(tmp_path, caplog) -> None:
    import time

    free = {"bytes": 10**9}
    flight_log = FlightLog(
        tmp_path, min_free_bytes=100 * 10**6, free_bytes=lambda path: free["bytes"]
    )
    for j in range(100):
        flight_log.put("/control", j * 1e-2, _control(j))
    time.sleep(1.3)
    free["bytes"] = 50 * 10**6  # the disk fills up
    time.sleep(1.3)
    for j in range(100):
        flight_log.put("/control", 10 + j * 1e-2, _control(j))
    time.sleep(0.5)
    flight_log.close()
    assert flight_log.problem is not None
    assert "50 MB free" in flight_log.problem
    assert "min_free_mb" in flight_log.problem
    assert "event=flight_log_stopped" in caplog.text
    assert len(read_log(flight_log.path)["/control"]) == 100  # finished and readable
    assert flight_log.dropped == 100  # the messages after the stop, counted


def test_no_log_is_begun_on_a_disk_already_too_full(tmp_path) -> None:
    flight_log = FlightLog(tmp_path, min_free_bytes=10**9, free_bytes=lambda path: 10**6)
    flight_log.put("/control", 0.0, _control(0))
    flight_log.close()
    assert flight_log.path is None
    assert list(tmp_path.iterdir()) == []
    assert "1 MB free" in flight_log.problem


def _fill_until_stopped(flight_log: FlightLog, messages: int) -> None:
    import time

    for j in range(messages):
        flight_log.put("/control", j * 1e-2, _control(j) | {"pad": "x" * 400})
        if j % 200 == 0:
            time.sleep(0.05)  # let the writer write (and fail) as the loop would
    deadline = time.monotonic() + 5.0
    while flight_log.problem is None and time.monotonic() < deadline:
        time.sleep(0.05)


def _assert_stopped_and_closed(flight_log: FlightLog, caplog, messages: int) -> None:
    import time

    t0 = time.monotonic()
    flight_log.close(timeout_s=3.0)
    assert time.monotonic() - t0 < 3.5  # it used to wait forever on the full queue
    assert flight_log.problem is not None
    assert "No space left on device" in flight_log.problem
    assert "event=flight_log_stopped" in caplog.text
    assert flight_log.dropped > 0  # what came after the error, counted
    assert flight_log.written + flight_log.dropped <= messages
    assert not flight_log._thread.is_alive()


def test_a_disk_that_is_really_full_stops_the_log_says_why_and_close_returns(tmp_path, caplog):
    """Issue 13, item 10: a 256 kB tmpfs, min_free_mb 0. The write fails with ENOSPC; the
    writer thread used to die silently and close() to hang once the queue was full."""
    import pytest

    mount = tmp_path / "small"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        flight_log = FlightLog(mount, max_queue=256, min_free_bytes=0)
        _fill_until_stopped(flight_log, 20_000)
        _assert_stopped_and_closed(flight_log, caplog, 20_000)
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_a_write_that_fails_stops_the_log_whatever_the_filesystem(tmp_path, caplog, monkeypatch):
    """The same without a mount: the file's writes fail with ENOSPC after 64 kB."""
    import builtins
    import errno

    real_open = builtins.open

    class FullDisk:
        def __init__(self, f) -> None:
            self._f, self._room = f, 64 * 1024

        def write(self, data) -> int:
            if len(data) > self._room:
                raise OSError(errno.ENOSPC, "No space left on device")
            self._room -= len(data)
            return self._f.write(data)

        def __getattr__(self, name):
            return getattr(self._f, name)

    def full_open(path, mode="r", *args, **kwargs):
        f = real_open(path, mode, *args, **kwargs)
        return FullDisk(f) if str(path).endswith(".mcap") and "w" in mode else f

    monkeypatch.setattr(builtins, "open", full_open)
    flight_log = FlightLog(tmp_path, max_queue=256, min_free_bytes=0)
    _fill_until_stopped(flight_log, 20_000)
    _assert_stopped_and_closed(flight_log, caplog, 20_000)


def test_long_arrays_are_written_a_slice_at_a_time_and_read_back_the_same(tmp_path, monkeypatch):
    """json's C encoder holds the GIL for a whole call: a 4,161-point scan in one call held
    the control thread up for 15 ms (on PX4 SITL: five slow ticks in a row, a Hold). Long
    ndarrays go out 128 rows a call, as the same bytes one call would have made."""
    import json

    import numpy as np

    from companion.flightlog import log as flight_log

    rng = np.random.default_rng(3)
    cloud = rng.normal(size=(4161, 3))
    with_nan = rng.normal(size=300)
    with_nan[7] = np.nan
    messages = [
        {"t_s": 1.5, "scan_stamp_s": 1.4, "points_ned_m": cloud},
        {"t_s": 2.0, "points_ned_m": cloud[:500].astype(np.float32),
         "weights": with_nan, "rows": rng.integers(0, 6, 500)},
        {"t_s": 3.0, "h1": float("inf"), "nested": {"a": [1, 2.5, None]}, "short": cloud[:3]},
    ]  # fmt: skip
    for m in messages:
        one_call = json.dumps(
            flight_log._finite_or_none({k: v.tolist() if hasattr(v, "tolist") else v
                                        for k, v in m.items()}),
            separators=(",", ":"),
        ).encode()  # fmt: skip
        assert flight_log.json_record(m) == one_call
    largest = []
    real_dumps = json.dumps
    monkeypatch.setattr(
        flight_log.json, "dumps", lambda obj, **kw: largest.append(len(obj) if isinstance(
            obj, list) else 0) or real_dumps(obj, **kw),
    )  # fmt: skip
    log = FlightLog(tmp_path)
    log.put("/cloud", 1.5, messages[0])
    log.close()
    monkeypatch.setattr(flight_log.json, "dumps", real_dumps)
    assert 0 < max(largest) <= flight_log._ROWS_PER_CALL
    assert read_log(log.path)["/cloud"][0]["points_ned_m"] == cloud.tolist()
