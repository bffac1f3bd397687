from __future__ import annotations

import subprocess
import sys
import textwrap

from companion.edges.flight_log import FlightLog, read_log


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
        from companion.edges.flight_log import FlightLog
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
