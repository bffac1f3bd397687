"""``companion bench soak``: the whole app flown for a long time, with garbage thrown at it,
and its memory and file handles watched (issue 13).

The mocked PX4, the simulated LiDAR over Zenoh and the app, unchanged, as processes on
loopback ports picked free. The operator channel steers a new random velocity each second
(at most 1 m/s, in a 10 m room the LiDAR sees); every ``--garbage-every-s`` it also gets
teleop garbage, and the LiDAR's key malformed and blind clouds. Every ``--sample-s`` the
app's and its perception child's resident memory (``VmRSS``) and open file descriptors are
read from ``/proc``. A Hold (a fault: on a machine busy enough the loop overruns) is answered
as the design says: an explicit engage each second until it flies again; the holds are counted.
The table ends with the growth over the second half of the run (what a
leak shows as; the first half includes the map filling up and the caches warming); the run
is ``bounded`` when memory grew by less than ``--max-growth`` (10%) over it and no process
holds more descriptors at the end than at its midpoint (plus 4).
"""

from __future__ import annotations

import contextlib
import json
import random
import signal
import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .common import machine_info, publish

ROOM = {
    "objects": [
        {"type": "plane", "z": 0.0},
        {"type": "box", "center": [6.0, 0.0, -1.5], "size": [0.4, 12.0, 3.0]},
        {"type": "box", "center": [-6.0, 0.0, -1.5], "size": [0.4, 12.0, 3.0]},
        {"type": "box", "center": [0.0, 6.0, -1.5], "size": [12.0, 0.4, 3.0]},
        {"type": "box", "center": [0.0, -6.0, -1.5], "size": [12.0, 0.4, 3.0]},
        {"type": "cylinder", "center": [2.0, 2.0, -1.5], "radius": 0.3, "height": 3.0},
    ]
}


def _rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _fds(pid: int) -> int | None:
    try:
        return len(list(Path(f"/proc/{pid}/fd").iterdir()))
    except OSError:
        return None


def _children(pid: int) -> list[int]:
    out = []
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            out += [int(c) for c in (task / "children").read_text().split()]
    except OSError:
        pass
    return out


def _perception_child(children: list[int]) -> int | None:
    """The perception process among the app's children (multiprocessing's spawn also starts
    a resource tracker, which is not it)."""
    for pid in children:
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmdline and b"resource_tracker" not in cmdline:
            return pid
    return None


def _send(port: int, datagrams: list[bytes]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for d in datagrams:
            s.sendto(d, ("127.0.0.1", port))


def main(
    minutes: float,
    sample_s: float,
    garbage_every_s: float,
    max_growth: float,
    json_path: Path | None,
    seed: int = 0,
) -> dict:
    import zenoh

    from ..edges.zenoh_session import zenoh_config
    from ..perception.pointcloud import encode_pointcloud2
    from ..sim.processes import (
        AppProcess,
        MockPx4Process,
        SimLidarProcess,
        free_tcp_port,
        free_udp_port,
        wait_until,
    )

    # SIGTERM (a kill, systemd, CI's timeout) unwinds through the finally below, which stops
    # the mock, the app and the LiDAR; by default it would leave them running.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    rng = random.Random(seed)
    tmp = Path(tempfile.mkdtemp(prefix="companion-soak-"))
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    mock = MockPx4Process(tmp, free_udp_port())
    app = AppProcess(
        tmp,
        mock.app_port,
        {
            "perception": {"enabled": True, "listen": [endpoint]},
            "flight_log": {"directory": str(tmp / "log"), "min_free_mb": 20},
        },
    )
    lidar = SimLidarProcess(tmp / "lidar", ROOM, mock.control_port, endpoint)
    session = zenoh.open(zenoh_config("peer", [], [endpoint]))
    clouds = session.declare_publisher("ouster/points")
    blind = encode_pointcloud2(np.full((64 * 32, 3), np.nan), 1.0, "os_sensor", 64)
    rows: list[dict] = []
    try:
        wait_until(lambda: app.status()["state"] == "flying", 90, "the app to fly")
        start = time.monotonic()
        end = start + 60.0 * minutes
        next_sample = next_garbage = start
        velocity = [0.0, 0.0, 0.0]
        next_turn = start
        holds, last_state = 0, "flying"
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= next_turn:
                heading = rng.uniform(0, 2 * np.pi)
                speed = rng.uniform(0.0, 1.0)
                velocity = [speed * np.cos(heading), speed * np.sin(heading), 0.0]
                next_turn = now + 1.0
            command = {"cmd": "velocity", "ned": velocity}
            _send(app.operator_port, [json.dumps(command).encode()])
            if now >= next_garbage:
                next_garbage = now + garbage_every_s
                _send(app.operator_port, [b"[" * 1000, b"{", rng.randbytes(300)])
                for payload in (b"garbage", blind, rng.randbytes(4000)):
                    clouds.put(payload)
            if now >= next_sample:
                next_sample = now + sample_s
                rows.append(_sample(now - start, app, _children(app.proc.pid)))
                r = rows[-1]
                if r["state"] in ("holding", "yielded", "engage_failed"):
                    _send(app.operator_port, [b'{"cmd": "engage"}'])
                    holds += last_state == "flying"
                last_state = r["state"]
                print(
                    f"  {r['t_s']:7.0f} s  app {r['app_rss_mb']:.0f} MB, {r['app_fds']} fds; "
                    f"perception {r['child_rss_mb']:.0f} MB, {r['child_fds']} fds; "
                    f"{r['state']}",
                    flush=True,
                )
            time.sleep(0.05)
        rows.append(_sample(time.monotonic() - start, app, _children(app.proc.pid)))
    finally:
        session.close()
        lidar.stop()
        app.stop()
        mock.stop()
    result = _verdict(rows, max_growth)
    result.update(
        machine=machine_info(), minutes=minutes, samples=rows, directory=str(tmp), holds=holds
    )
    publish(_table(rows, result), result, json_path)
    return result


def _sample(t_s: float, app, children: list[int]) -> dict:
    status = {}
    with contextlib.suppress(OSError, ValueError):
        status = app.status()
    child = _perception_child(children)
    return {
        "t_s": t_s,
        "app_rss_mb": _rss_mb(app.proc.pid) or 0.0,
        "app_fds": _fds(app.proc.pid) or 0,
        "child_rss_mb": (_rss_mb(child) if child else None) or 0.0,
        "child_fds": (_fds(child) if child else None) or 0,
        "state": status.get("state", "no answer"),
        "clouds": status.get("clouds"),
    }


def _verdict(rows: list[dict], max_growth: float) -> dict:
    mid = rows[len(rows) // 2]
    last = rows[-1]
    growth = {
        key: (last[key] - mid[key]) / mid[key] if mid[key] else 0.0
        for key in ("app_rss_mb", "child_rss_mb")
    }
    fds = {key: last[key] - mid[key] for key in ("app_fds", "child_fds")}
    bounded = all(g < max_growth for g in growth.values()) and all(d <= 4 for d in fds.values())
    # Flying at the end, and never anything but flying or recovering from a Hold.
    recovered = rows[-1]["state"] == "flying" and all(
        r["state"] in ("flying", "holding", "engaging") for r in rows
    )
    share = sum(r["state"] == "flying" for r in rows) / len(rows)
    return {"growth_second_half": growth, "fds_second_half": fds, "bounded": bounded,
            "recovered": recovered, "flying_share": share}  # fmt: skip


def _table(rows: list[dict], result: dict) -> str:
    lines = [
        "| t (s) | app RSS (MB) | app fds | perception RSS (MB) | perception fds | state |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    step = max(1, len(rows) // 20)
    for r in rows[::step] + ([rows[-1]] if (len(rows) - 1) % step else []):
        lines.append(
            f"| {r['t_s']:.0f} | {r['app_rss_mb']:.1f} | {r['app_fds']} | "
            f"{r['child_rss_mb']:.1f} | {r['child_fds']} | {r['state']} |"
        )
    g, f = result["growth_second_half"], result["fds_second_half"]
    lines.append(
        f"second half: app RSS {100 * g['app_rss_mb']:+.1f}%, perception RSS "
        f"{100 * g['child_rss_mb']:+.1f}%, fds {f['app_fds']:+d} / {f['child_fds']:+d}: "
        f"{'bounded' if result['bounded'] else 'NOT BOUNDED'}; "
        f"flying in {100 * result['flying_share']:.0f}% of the samples, "
        f"{result['holds']} holds, "
        f"{'flying again after each' if result['recovered'] else 'NOT RECOVERED'}"
    )
    return "\n".join(lines)
