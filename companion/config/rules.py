"""The rules between settings that the schema cannot say field by field: the link and the
simulator, the sensor's extrinsic and the perception window, Zenoh keys and endpoints, the
operator channel's address, the Zenoh files. Each returns its errors as lines naming the key."""

from __future__ import annotations

import ipaddress
import re
from pathlib import Path

import numpy as np

from ..core.frames import rotation_problem
from .schema import PerceptionSection, Settings


def cross_field_errors(s: Settings) -> list[str]:
    """Every rule between sections (perception, the filter, teleop, the link), one line each."""
    errors: list[str] = []
    errors += _vehicle_link_errors(s)
    errors += _perception_errors(s.perception)
    errors += _endpoint_errors(s)
    errors += _bind_address_errors(s.operator.bind_address)
    errors += _zenoh_file_errors(
        [
            ("perception.zenoh_config_file", s.perception.zenoh_config_file),
            ("teleop.zenoh.config_file", s.teleop.zenoh.config_file),
            ("external_odometry.zenoh_config_file", s.external_odometry.zenoh_config_file),
        ]
    )
    errors += _external_odometry_errors(s.external_odometry)
    if "/" not in s.teleop.zenoh.key.strip("/") or "*" in s.teleop.zenoh.key:
        errors.append(
            f"teleop.zenoh.key {s.teleop.zenoh.key!r}: give the ground station's own key "
            "(e.g. companion/teleop/ground): no wildcards, and a parent under which any "
            "other key is ignored and counted"
        )
    if s.px4.rate_lag_s > 2.0 * s.px4.actuation_lag_s:
        errors.append(
            f"px4.rate_lag_s = {s.px4.rate_lag_s!r}: must be <= 2 x px4.actuation_lag_s "
            f"({2.0 * s.px4.actuation_lag_s:g} s): the dead time is actuation_lag_s - "
            "rate_lag_s / 2 (companion actuation-lag ULOG measures both)"
        )
    return errors


def _vehicle_link_errors(s: Settings) -> list[str]:
    """What only a simulator may do. A simulator is ``px4.simulation: true`` on a UDP link on
    the loopback (and PX4 must agree once connected: app/simulation.py); anything else is a
    vehicle, where nothing arms by itself, no network message alone engages or steers
    (engaging takes the joystick's engage button or the pilot's Offboard switch), and the
    filter always filters."""
    url = s.px4.connection_url
    if s.px4.simulation and not _is_loopback_udp(url):
        return [
            f"px4.simulation = True: a simulator is reached over UDP on the loopback "
            f"(px4.connection_url is {url!r})"
        ]
    if is_simulator(s):
        return []
    where = (
        "only allowed with px4.simulation: true against a simulator on the loopback "
        f"(px4.connection_url is {url!r})"
    )
    errors = []
    if s.operator.port and s.teleop.source == "operator":
        errors.append(
            "teleop.source = operator with operator.port set: the UDP operator channel has no "
            "authentication and must not steer a vehicle (it answers status only there); "
            "use teleop.source joystick or zenoh (with TLS)"
        )
    if not s.filter.enabled:
        errors.append(f"filter.enabled = False: {where}")
    if s.px4.engage == "auto":
        errors.append(f"px4.engage = auto arms and takes off by itself: {where}")
    if s.operator.allow_fault_injection:
        errors.append(f"operator.allow_fault_injection = True: {where}")
    if s.px4.engage == "operator" and not (
        s.teleop.source == "joystick" and s.teleop.joystick.engage_button
    ):
        errors.append(
            "px4.engage = operator on a vehicle needs the joystick's engage button "
            "(teleop.source: joystick and teleop.joystick.engage_button), since an engage "
            "request over the network is refused there; or use px4.engage: pilot"
        )
    return errors


def _perception_errors(pc: PerceptionSection) -> list[str]:
    """What the schema's types cannot say of the perception section."""
    errors = []
    R = np.array(pc.sensor_rotation_body, dtype=float)
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0.0:
        errors.append(
            f"perception.sensor_rotation_body = {R.tolist()}: not a rotation (it must be "
            "orthonormal with determinant +1; a scaled matrix or a reflection would misplace "
            "every obstacle)"
        )
    if pc.min_range_m >= pc.max_range_m:
        errors.append(
            f"perception.min_range_m = {pc.min_range_m!r}: must be < perception.max_range_m "
            f"({pc.max_range_m!r}): no return would be kept"
        )
    for axis, (low, high) in enumerate(zip(pc.self_box_min_m, pc.self_box_max_m, strict=True)):
        if low >= high:
            errors.append(
                f"perception.self_box_min_m[{axis}] = {low!r}: must be < "
                f"perception.self_box_max_m[{axis}] ({high!r})"
            )
    if pc.key is not None:
        errors += _key_errors("perception.key", pc.key)
    if pc.ros2_topic is not None and not _ROS2_TOPIC.match(pc.ros2_topic):
        errors.append(
            f"perception.ros2_topic = {pc.ros2_topic!r}: give a fully qualified ROS 2 topic "
            "name (e.g. /ouster/points: '/'-separated tokens of letters, digits and '_', "
            "none starting with a digit)"
        )
    if pc.enabled and pc.key is None and pc.ros2_topic is None:
        errors.append(
            "perception.key and perception.ros2_topic are both null: perception would "
            "subscribe to nothing (give the bridge's key, the rmw_zenoh topic, or both)"
        )
    return errors


# A fully qualified ROS 2 topic name (design article 140): /token[/token...].
_ROS2_TOPIC = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")


def _key_errors(name: str, key: str) -> list[str]:
    """A Zenoh key the app subscribes to: one concrete key, no wildcard (``*``, ``**``,
    ``$*``) that would take any publisher's data as the LiDAR's."""
    if not key or "*" in key or "$" in key:
        return [f"{name} = {key!r}: give one concrete key (e.g. ouster/points), no wildcards"]
    try:
        import zenoh

        zenoh.KeyExpr(key)
    except Exception as exc:  # zenoh's own parser says what is wrong
        return [f"{name} = {key!r}: not a Zenoh key: {exc}"]
    return []


# Zenoh's locators: <protocol>/<address>; for the IP protocols <host>:<port>.
_IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_OTHER_PROTOCOLS = ("unixsock-stream", "unixpipe", "serial", "vsock")
_HOST_PORT = re.compile(r"^(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9.-]+):(\d{1,5})$")


def _endpoint_errors(s: Settings) -> list[str]:
    errors = []
    for name, endpoints in (
        ("perception.listen", s.perception.listen),
        ("perception.connect", s.perception.connect),
        ("teleop.zenoh.listen", s.teleop.zenoh.listen),
        ("teleop.zenoh.connect", s.teleop.zenoh.connect),
        ("external_odometry.listen", s.external_odometry.listen),
        ("external_odometry.connect", s.external_odometry.connect),
    ):
        for i, endpoint in enumerate(endpoints):
            why = _endpoint_problem(endpoint, listening=name.endswith("listen"))
            if why:
                errors.append(f"{name}[{i}] = {endpoint!r}: {why}")
    return errors


def _endpoint_problem(endpoint: str, listening: bool) -> str | None:
    locator = endpoint.split("#", 1)[0]  # "#..." carries Zenoh's own options
    protocol, slash, address = locator.partition("/")
    if not slash or not address:
        return "a Zenoh endpoint is <protocol>/<address>, e.g. tcp/192.168.1.10:7447"
    if protocol in _OTHER_PROTOCOLS:
        return None
    if protocol not in _IP_PROTOCOLS:
        known = ", ".join(_IP_PROTOCOLS + _OTHER_PROTOCOLS)
        return f"unknown protocol {protocol!r} (one of {known})"
    match = _HOST_PORT.match(address)
    if match is None:
        return "the address must be <host>:<port> (an IPv6 host in brackets)"
    port = int(match.group(2))
    if not (0 if listening else 1) <= port <= 65535:
        return f"port {port} is not a port"
    return None


def _bind_address_errors(address: str) -> list[str]:
    try:
        ip = ipaddress.ip_address(address)
    except ValueError:
        return [f"operator.bind_address = {address!r}: not an IP address (e.g. 127.0.0.1)"]
    if not ip.is_loopback:
        return [
            f"operator.bind_address = {address!r}: the operator channel has no authentication: "
            "it is bound to the loopback only (127.0.0.1 or ::1)"
        ]
    return []


def _zenoh_file_errors(files: list[tuple[str, str]]) -> list[str]:
    errors = []
    for key, path in files:
        if not path:
            continue
        if not Path(path).is_file():
            errors.append(f"{key}: no such file {path!r}")
            continue
        try:
            import zenoh

            zenoh.Config.from_file(path)
        except Exception as exc:  # zenoh's own parser says what is wrong
            errors.append(f"{key}: {path} is not a valid Zenoh configuration: {exc}")
    return errors


def is_simulator(s: Settings) -> bool:
    """The config says simulator, over a link a simulator can be on (PX4 must agree too)."""
    return s.px4.simulation and _is_loopback_udp(s.px4.connection_url)


def _is_loopback_udp(url: str) -> bool:
    return url.startswith(("udpin://127.0.0.1:", "udp://127.0.0.1:", "udpout://127.0.0.1:"))


def _external_odometry_errors(eo) -> list[str]:
    errors = []
    problem = rotation_problem(eo.body_rotation)
    if problem is not None:
        errors.append(f"external_odometry.body_rotation is {problem}: give PX4's body axes "
                      "of the odometry's (rows)")  # fmt: skip
    if eo.reset_jump_m >= eo.max_jump_m:
        errors.append(
            f"external_odometry.reset_jump_m = {eo.reset_jump_m!r}: must be below max_jump_m "
            f"({eo.max_jump_m!r}); a jump between them is a relocalisation, beyond is refused"
        )
    if eo.enabled and eo.key is None and eo.ros2_topic is None:
        errors.append("external_odometry.enabled with neither key nor ros2_topic: nothing "
                      "to subscribe")  # fmt: skip
    return errors
