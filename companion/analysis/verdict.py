"""A simulated run's verdict: what it showed, or that it showed nothing.

    collision  the vehicle touched a surface (truth)
    below eps  no collision, but it came closer to a surface than eps (truth)
    void       the run did not do what it was for: the app faulted, held, yielded or failed
               to engage, never flew the scenario (too few flying ticks for its length), or
               its operator started with the vehicle already closer than eps
    pass       flew the whole scenario, never closer than eps

A collision or an eps breach is reported even when the run is also void (a void run that
collided still collided); a void run is never a pass.

Where the run starts. The operator starts once the app flies at the altitude asked, and the
vehicle is then where the autopilot's takeoff and the climb left it, not at the scenario's
start pose (checked clear): on PX4 SITL the takeoff drifted it 0.4-0.8 m east of the spawn
point in every one of 24 runs, its Hold wanders up to 1 m on a busy machine, and its EKF's
height is 0.1-0.4 m off. A run that starts closer than eps cannot show that the filter keeps
eps, only that it lets the vehicle come no closer. Such a run is void (the reason gives the
distance), and below eps only if it came closer than its start by more than ``START_SLACK_M``.
"""

from __future__ import annotations

LEFT_THE_FLIGHT = ("holding", "yielded", "engage_failed")
MIN_FLOWN_SHARE = 0.9  # of the scenario's duration, at the loop's rate
START_SLACK_M = 0.02  # the tolerance on eps


def void_reasons(
    events: list[dict], flying_ticks: int, duration_s: float, rate_hz: float, collided: bool
) -> list[str]:
    reasons = []
    for e in events:
        detail = e.get("detail") or {}
        if e.get("event") == "state" and detail.get("new") in LEFT_THE_FLIGHT:
            reasons.append(f"the app went to {detail['new']}: {detail.get('reason')}")
    # A collision ends the run early (no collision physics): that is not a void run.
    expected = MIN_FLOWN_SHARE * duration_s * rate_hz
    if not collided and flying_ticks < expected:
        reasons.append(f"flew {flying_ticks} control ticks, fewer than {expected:.0f}")
    return reasons


def start_reason(start_distance_m: float, eps_m: float) -> str | None:
    """The void reason of a run that started closer than eps (module docstring), or None."""
    if start_distance_m < eps_m:
        return (
            f"started {start_distance_m:.3f} m from a surface, closer than eps {eps_m:g} m "
            "(where the takeoff and the climb left the vehicle)"
        )
    return None


def verdict(
    collided: bool,
    min_distance_m: float,
    eps_m: float,
    void: list[str],
    start_distance_m: float = float("inf"),
) -> str:
    if collided:
        return "collision"
    if min_distance_m < min(eps_m, start_distance_m - START_SLACK_M):
        return "below eps"
    return "void" if void else "pass"
