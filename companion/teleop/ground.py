"""``companion teleop``: the ground station's side. A local joystick, mapped as on the vehicle
(the ``teleop.joystick`` section of a config file), published over Zenoh at a fixed rate.

While the joystick is missing nothing is sent, so the vehicle's teleop times out and it
hovers; the dead-man released is sent as ``enable: false`` (an immediate hover).
"""

from __future__ import annotations

import argparse
import asyncio
import logging

from .joystick import Joystick
from .zenoh_link import TeleopPublisher

log = logging.getLogger("companion.teleop")


async def run_ground_teleop(args: argparse.Namespace) -> int:
    from ..config import ConfigError, load_settings
    from .mapping import stick_mapping

    try:
        settings = load_settings(args.config).settings
    except ConfigError as exc:
        log.error("event=config_invalid error=%s", exc)
        return 2
    mapping = stick_mapping(settings)
    device = args.device or settings.teleop.joystick.device
    if not device:
        log.error("event=no_joystick reason='give --device or teleop.joystick.device'")
        return 2
    stop = asyncio.Event()
    joystick = Joystick(device)
    z = settings.teleop.zenoh
    publisher = TeleopPublisher(
        args.mode or z.mode,
        z.listen if args.listen is None else args.listen,
        z.connect if args.connect is None else args.connect,
        args.key or z.key,
        z.config_file if args.zenoh_config is None else args.zenoh_config,
    )
    reader = asyncio.get_running_loop().create_task(joystick.run(stop))
    from .mapping import stick_command

    try:
        period = 1.0 / args.rate_hz
        while True:
            if joystick.connected:
                publisher.put(stick_command(joystick.state, mapping))
            await asyncio.sleep(period)
    finally:
        stop.set()
        reader.cancel()
        publisher.close()
