"""The runnable examples run, and do what they say."""

from __future__ import annotations

import asyncio
import importlib.util
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from companion.edges.operator import OperatorChannel
from companion.sim.processes import free_udp_port

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_filter_example_brakes_before_the_wall():
    example = _load("filter_one_state")
    from companion.config import load_settings
    from companion.safety import CBFParams, ControllerGains, FilterParams

    product = load_settings()
    for params in (
        (CBFParams(), FilterParams(), ControllerGains()),
        (product.cbf, product.filter, product.controller),
    ):
        value, result = example.filter_once(*params)
        assert value.h < 0.0  # 2 m/s at a wall 2 m ahead is too fast for either
        assert result.active
        assert all(name.startswith("collision") for name in result.active)
        assert result.u_safe[1] > 0.1  # pitch up (FRD): the thrust tilts back, braking
        assert np.allclose(result.u_ref, 0.0, atol=1e-9)  # the operator asked to go on


def test_the_filter_example_prints_both_parameter_sets():
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "filter_one_state.py")],
        capture_output=True, text=True, timeout=60, check=True,
    ).stdout  # fmt: skip
    assert "the paper's Table II:" in out
    assert "the product's defaults:" in out
    assert out.count("active: collision") == 2


class ServedChannel:
    """The app's real OperatorChannel on a free loopback port, in a thread of its own."""

    def __init__(self) -> None:
        self.port = free_udp_port()
        self.channel = OperatorChannel(lambda: self.status, allow_engage=True, allow_steer=True)
        self.status = {"state": "flying", "px4_mode": "OFFBOARD", "position_ned": [0.0, 0.0, -1.3],
                       "filter_active": []}  # fmt: skip
        self.commands: list[list[float]] = []
        self.loop = asyncio.new_event_loop()
        started = threading.Event()

        def serve() -> None:
            asyncio.set_event_loop(self.loop)
            self.loop.run_until_complete(
                self.loop.create_datagram_endpoint(
                    lambda: self.channel, local_addr=("127.0.0.1", self.port)
                )
            )
            started.set()
            self.loop.run_forever()

        self.thread = threading.Thread(target=serve, daemon=True)
        self.thread.start()
        started.wait(5)
        original = self.channel._handle

        def record(request):
            reply = original(request)
            if request.get("cmd") == "velocity":
                self.commands.append(self.channel.command.velocity_ned.tolist())
            return reply

        self.channel._handle = record

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)


def test_the_operator_client_streams_its_velocity_then_stops():
    served = ServedChannel()
    try:
        result = subprocess.run(
            [sys.executable, str(EXAMPLES / "operator_client.py"), "--port", str(served.port),
             "--north", "0.7", "--seconds", "1.0", "--engage"],
            capture_output=True, text=True, timeout=30,
        )  # fmt: skip
    finally:
        served.close()
    assert result.returncode == 0, result.stderr
    assert "app: flying, PX4 in OFFBOARD" in result.stdout
    assert len(served.commands) >= 10  # 20 Hz for a second, on a busy machine too
    assert served.commands[0] == [0.7, 0.0, 0.0]
    assert served.commands[-1] == [0.0, 0.0, 0.0]  # the stop
    assert served.channel.engage_requested


def test_the_operator_client_says_when_the_app_refuses_to_be_steered():
    served = ServedChannel()
    served.channel.allow_steer = False  # a vehicle link: status only
    try:
        result = subprocess.run(
            [sys.executable, str(EXAMPLES / "operator_client.py"), "--port", str(served.port),
             "--seconds", "1.0"],
            capture_output=True, text=True, timeout=30,
        )  # fmt: skip
    finally:
        served.close()
    assert result.returncode == 1
    assert "velocity refused: velocity over the operator channel is refused" in result.stderr
