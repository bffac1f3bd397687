"""A minimal offboard client: fly the companion app from a script over its operator channel.

    python examples/operator_client.py --port PORT --north 0.5 --seconds 4

The channel is JSON datagrams on a loopback UDP port (``operator.port`` in the app's
configuration; ``edges/operator.py``). This asks for the app's status, then sends a velocity
(NED, m/s) at 20 Hz for ``--seconds`` and a stop, printing the state once a second. The app
shapes every command (speed, climb and yaw limits) and the safety filter makes it safe; when
the commands stop for ``teleop.timeout_s`` it hovers. Steering (and ``--engage``) are taken
only on a simulator's link: on a vehicle the channel answers status only.
"""

from __future__ import annotations

import argparse
import json
import socket
import sys
import time


def request(sock: socket.socket, port: int, message: dict) -> dict:
    """One request and its reply (the app answers every datagram)."""
    sock.sendto(json.dumps(message).encode(), ("127.0.0.1", port))
    reply, _ = sock.recvfrom(65536)
    return json.loads(reply)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--port", type=int, required=True, help="the app's operator.port")
    parser.add_argument("--north", type=float, default=0.5, help="m/s")
    parser.add_argument("--east", type=float, default=0.0, help="m/s")
    parser.add_argument("--down", type=float, default=0.0, help="m/s (negative climbs)")
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--engage", action="store_true", help="ask for Offboard first")
    args = parser.parse_args(argv)

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.settimeout(1.0)
        status = request(sock, args.port, {"cmd": "status"})
        print(f"app: {status['state']}, PX4 in {status['px4_mode']}")
        if args.engage:
            reply = request(sock, args.port, {"cmd": "engage"})
            if not reply["ok"]:
                print(f"engage refused: {reply['error']}", file=sys.stderr)
                return 1
        ned = [args.north, args.east, args.down]
        end, next_print = time.monotonic() + args.seconds, 0.0
        while (now := time.monotonic()) < end:
            reply = request(sock, args.port, {"cmd": "velocity", "ned": ned})
            if not reply["ok"]:
                print(f"velocity refused: {reply['error']}", file=sys.stderr)
                return 1
            if now >= next_print:
                status = request(sock, args.port, {"cmd": "status"})
                position = [round(c, 2) for c in status["position_ned"] or []]
                active = ", ".join(status["filter_active"] or []) or "idle"
                print(f"{status['state']}: position_ned {position}, filter {active}")
                next_print = now + 1.0
            time.sleep(0.05)
        request(sock, args.port, {"cmd": "velocity", "ned": [0.0, 0.0, 0.0]})
        print("stopped: the app brakes to a hover")
    return 0


if __name__ == "__main__":
    sys.exit(main())
