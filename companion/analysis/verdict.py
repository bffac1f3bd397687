"""A simulated run's verdict: what it showed, or that it showed nothing.

    collision  the vehicle touched a surface (truth)
    below eps  no collision, but it came closer to a surface than eps (truth)
    void       the run did not do what it was for: the app faulted, held, yielded or failed
               to engage, or never flew the scenario (too few flying ticks for its length)
    pass       flew the whole scenario, never closer than eps

A collision or an eps breach is reported even when the run is also void (a void run that
collided still collided); a void run is never a pass.
"""

from __future__ import annotations

LEFT_THE_FLIGHT = ("holding", "yielded", "engage_failed")
MIN_FLOWN_SHARE = 0.9  # of the scenario's duration, at the loop's rate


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


def verdict(collided: bool, min_distance_m: float, eps_m: float, void: list[str]) -> str:
    if collided:
        return "collision"
    if min_distance_m < eps_m:
        return "below eps"
    return "void" if void else "pass"
