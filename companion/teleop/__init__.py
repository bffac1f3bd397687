"""Teleop: the operator's velocity commands, from a joystick (evdev) or over Zenoh."""
