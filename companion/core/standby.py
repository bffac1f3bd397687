"""The setpoint streamed while PX4, not the app, flies: level the vehicle and brake.

PX4 accepts Offboard only on a setpoint stream, so the app streams before it engages and
while it is out of control (engaging, yielded, in Hold). Whatever it streams is what PX4
flies the moment it switches to Offboard, and the app learns of the switch only from PX4's
status, up to a heartbeat (about 1 s on PX4 SITL) later. Those setpoints used to be the
reference controller's and the filter's answers computed as if nothing flew them: the thrust
estimate reset to the hover each tick, the commands in flight forgotten. Flown by PX4 for
the 0.1-0.5 s before the app saw Offboard, they fed back on themselves: in the chaos flight
at a wall on PX4 SITL the thrust rate asked grew from -7 to -1,982 N/s in 0.2 s, the
throttle sent fell to 0, and the vehicle fell from 2 m into the ground at 4.3 m/s.

So until the app is in control it streams a setpoint that is safe to fly by itself, with
no state of its own to be wrong: the body rates that turn the thrust axis towards the one a
velocity-braking acceleration needs, and the throttle that gives that acceleration's
vertical part at the hover throttle. With ``v`` the NED velocity, ``R`` body to NED (FRD),
``g`` gravity and ``th_h`` the hover throttle:

    a     = clip(-k_v v, a_max)                 braking, within a_max per axis
    f     = a - g e3                            specific force the thrust must give (NED)
    b3*   = -f / |f|, tilted at most tilt_max    the body z axis wanted (FRD: z down)
    Omega = k_att R^T (b3 x b3*)                 roll and pitch rates towards it; yaw rate 0
    th    = th_h |f . R e3| / g                  hover throttle scaled by the force along b3

A plain proportional attitude loop and a velocity damper, stable whoever flies them and from
whichever tick PX4 starts to; once the app sees Offboard, the filter takes over from the
state the vehicle is in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StandbyParams:
    k_v_per_s: float = 1.0  # braking acceleration per m/s of speed
    a_max_m_s2: float = 2.0
    tilt_max_rad: float = math.radians(15.0)
    k_att_per_s: float = 4.0  # rad/s of rate per rad of tilt error
    rate_max_rad_s: float = 2.0
    throttle_band: float = 0.3  # the throttle stays within (1 +- band) x the hover's


def standby_setpoint(
    velocity_ned_m_s: np.ndarray,
    R_body_to_ned: np.ndarray,
    hover_throttle: float,
    g_m_s2: float = 9.81,
    p: StandbyParams = StandbyParams(),
) -> tuple[np.ndarray, float]:
    """(body rates FRD rad/s, throttle 0..1) that level the vehicle and brake it."""
    # Scalars, not numpy: it runs on every tick out of control, and numpy's small-array
    # calls cost 0.25 ms here against 10 us.
    v = [float(x) for x in velocity_ned_m_s]
    a = [min(max(-p.k_v_per_s * x, -p.a_max_m_s2), p.a_max_m_s2) for x in v]
    f = (a[0], a[1], a[2] - g_m_s2)  # the specific force the thrust must give (NED)
    norm = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
    want = [-f[0] / norm, -f[1] / norm, -f[2] / norm]  # the body z axis wanted (FRD: down)
    horizontal = math.hypot(want[0], want[1])
    if math.atan2(horizontal, want[2]) > p.tilt_max_rad:  # keep its heading, not its size
        scale = math.sin(p.tilt_max_rad) / horizontal
        want = [want[0] * scale, want[1] * scale, math.cos(p.tilt_max_rad)]
    R = R_body_to_ned
    b3 = (float(R[0][2]), float(R[1][2]), float(R[2][2]))
    cross = (
        b3[1] * want[2] - b3[2] * want[1],
        b3[2] * want[0] - b3[0] * want[2],
        b3[0] * want[1] - b3[1] * want[0],
    )
    # R^T cross, roll and pitch only (the yaw rate stays 0)
    rates = np.array(
        [
            sum(float(R[i][0]) * cross[i] for i in range(3)),
            sum(float(R[i][1]) * cross[i] for i in range(3)),
            0.0,
        ]
    )
    rates = np.clip(p.k_att_per_s * rates, -p.rate_max_rad_s, p.rate_max_rad_s)
    along_b3 = abs(f[0] * b3[0] + f[1] * b3[1] + f[2] * b3[2]) / g_m_s2
    throttle = hover_throttle * min(max(along_b3, 1.0 - p.throttle_band), 1.0 + p.throttle_band)
    return rates, min(max(throttle, 0.0), 1.0)
