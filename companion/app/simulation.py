"""Whether the autopilot is a simulator: from what PX4 reports of itself, not from the URL.

The simulator-only features (``auto`` engage, the filter bypass, the fault drills, an engage
or a velocity over the UDP operator channel) need ``px4.simulation: true`` in the config
*and* a UDP link on the loopback (``config/rules.py``), *and* PX4 saying, once connected, that it
is one. The URL alone used to decide; but mavlink-router on the loopback in front of a real
PX4 is a common vehicle setup (issue 13, item 6). What PX4 says:

- ``SYS_HITL`` 1 (HITL) or 2 (SIH running on the flight controller): simulated;
- AUTOPILOT_VERSION with USB vendor and product ids both 0: PX4 SITL (a flight controller
  reports its board's USB ids; the mock reports SITL's);
- anything else, or nothing (no AUTOPILOT_VERSION within the timeout): a vehicle.

When the config says simulation and PX4 says vehicle, the app refuses to fly (exit 2, which
systemd does not restart) and says what PX4 reported.
"""

from __future__ import annotations

from ..edges.px4 import AutopilotIdentity


def reports_simulation(identity: AutopilotIdentity) -> tuple[bool, str]:
    """(is it a simulator, what PX4 reported, in words for the log)."""
    hitl = identity.sys_hitl
    if hitl in (1, 2):
        return True, f"SYS_HITL={hitl} ({'HITL' if hitl == 1 else 'SIH on the flight controller'})"
    if identity.vendor_id is None or identity.product_id is None:
        return False, "no AUTOPILOT_VERSION (its identity unknown)"
    ids = f"USB vendor 0x{identity.vendor_id:04x}, product 0x{identity.product_id:04x}"
    if identity.vendor_id == 0 and identity.product_id == 0:
        return True, f"{ids}: PX4 SITL"
    return False, f"a flight controller ({ids}), SYS_HITL={hitl}"
