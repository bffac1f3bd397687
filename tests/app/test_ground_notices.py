"""What the pilot's ground station is told (app/ground_notices.py): which notices, at which
MAV_SEVERITY, how often; and, on the simulated clock, that a flight tells it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.app import ground_notices as gn
from companion.sim.fast import run_fast
from companion.sim.scenario import load_scenario


@pytest.fixture
def notices():
    sent: list[tuple[int, str]] = []
    return gn.GroundNotices(lambda severity, text: sent.append((severity, text))), sent


def test_engage_yield_and_hold_at_px4s_severities(notices):
    n, sent = notices
    n.state_changed(0.0, "flying", "engaged", "OFFBOARD")
    n.state_changed(5.0, "yielded", "PX4 left offboard", "POSCTL")
    n.hold(9.0, "odometry stale (0.31 s old, timeout 0.3 s) and a very long explanation")
    n.state_changed(10.0, "streaming", "", "AUTO.LOITER")  # nothing to tell
    assert sent[0] == (gn.INFO, "CBF: engaged, safety filter flying")
    assert sent[1] == (gn.NOTICE, "CBF: yielded to PX4 (POSCTL)")
    severity, text = sent[2]
    assert severity == gn.CRITICAL
    assert text.startswith("CBF: Hold: odometry stale")
    assert len(text) == gn.STATUSTEXT_CHARS  # one STATUSTEXT's worth, cut
    assert len(sent) == 3


def test_braking_is_told_once_it_lasts_with_the_obstacles_distance_and_side(notices):
    n, sent = notices
    calls = []

    def nearest():
        calls.append(1)
        return np.array([0.0, -0.8, 0.0])  # west of the vehicle

    yaw_north = 0.0
    for k in range(20):  # 0.2 s of hard braking: not yet
        n.filter_step(k * 0.01, True, 2.0, nearest, yaw_north)
    assert sent == []
    assert calls == []
    for k in range(20, 40):
        n.filter_step(k * 0.01, True, 2.0, nearest, yaw_north)
    assert sent == [(gn.WARNING, "CBF: braking, obstacle 0.8 m left")]
    assert len(calls) == 1  # the search only when a notice is due
    for k in range(40, 200):  # still braking, within 3 s: no repeat
        n.filter_step(k * 0.01, True, 2.0, nearest, yaw_north)
    assert len(sent) == 1
    n.filter_step(2.5, False, 0.0, nearest, yaw_north)  # it let go
    for k in range(0, 40):
        n.filter_step(3.1 + k * 0.01, True, 2.0, nearest, math.pi / 2)  # facing east now
    assert sent[-1] == (gn.WARNING, "CBF: braking, obstacle 0.8 m behind")


def test_a_gentle_or_a_non_collision_intervention_is_not_braking(notices):
    n, sent = notices
    for k in range(100):
        n.filter_step(k * 0.01, True, 0.1, lambda: np.ones(3), 0.0)  # small
        n.filter_step(k * 0.01, False, 5.0, lambda: np.ones(3), 0.0)  # not a collision row
    assert sent == []


def test_a_flapping_condition_cannot_flood_the_radio(notices):
    n, sent = notices
    for k in range(600):  # perception flapping every 0.1 s for a minute
        n.perception(k * 0.1, k % 2 == 0, 0.6)
    assert len(sent) <= 60 / 5 * 2 + 2
    assert n.suppressed >= 250
    # the bucket: many kinds at once get at most 5, then about one a second
    m_sent: list = []
    m = gn.GroundNotices(lambda s, t: m_sent.append(t))
    for k in range(40):
        kind = gn.Kind(f"k{k}", gn.WARNING, 0.0)
        m.notify(k * 0.05, kind, f"thing {k}")
    assert 5 <= len(m_sent) <= 5 + 2 + 1
    # but Hold always goes out
    m.hold(2.0, "fault")
    assert m_sent[-1] == "CBF: Hold: fault"


def test_lidar_back_only_after_stale_was_told(notices):
    n, sent = notices
    n.perception(0.0, False, None)
    assert sent == []
    n.perception(1.0, True, None)
    n.perception(7.0, False, None)
    assert [t for _, t in sent] == ["CBF: LiDAR stale (no cloud yet), braking", "CBF: LiDAR back"]


def test_a_failing_sender_costs_only_the_notice():
    def broken(severity, text):
        raise OSError("link down")

    n = gn.GroundNotices(broken)
    assert n.notify(0.0, gn.ENGAGED, "engaged")  # no exception reaches the loop


@pytest.mark.parametrize(
    ("offset", "yaw", "word"),
    [
        ((1, 0, 0), 0.0, "ahead"),
        ((1, 0, 0), math.pi, "behind"),
        ((0, 1, 0), 0.0, "right"),
        ((1, 0, 0), math.pi / 2, "left"),
        ((0.2, 0.1, 1.0), 0.0, "below"),
        ((0.2, 0.1, -1.0), 0.0, "above"),
    ],
)
def test_directions_as_the_pilot_sees_them(offset, yaw, word):
    assert gn.direction_word(np.array(offset, dtype=float), yaw) == word


def test_a_flight_into_a_wall_tells_the_ground_station(tmp_path):
    wall = load_scenario("hallway").with_changes(
        name="wall", duration_s=10.0, expect_hover_at_end=False,
        scene=[{"type": "plane", "z": 0.0, "size": 40},
               {"type": "box", "center": [4.2, 0.0, -1.5], "size": [0.4, 6.0, 3.0]}],
    )  # fmt: skip
    summary = run_fast(wall, tmp_path)
    texts = [text for _, _, text in summary["statustexts"]]
    assert texts[0] == "CBF: engaged, safety filter flying"
    # Right after the hand-over (0.5 m up) the floor's row pushes it up ("below"); at the
    # wall ahead (its face at north 4.0) it brakes and is told so, with the wall's distance.
    ahead = [t for t in texts if t.startswith("CBF: braking") and t.endswith(" m ahead")]
    assert ahead, texts
    distance = float(ahead[-1].split("obstacle ")[1].split(" m")[0])
    position = summary["final_position_ned_m"]
    assert distance == pytest.approx(4.0 - position[0], abs=0.25)
    assert len(texts) <= 2 + summary["simulated_s"] / 3.0  # at most one braking per 3 s
