"""The pilot's ground station hears the filter (app/ground_notices.py): STATUSTEXT from the
app, through PX4, on its GCS link, as QGroundControl would.

Against the mock: the mock is the PX4, so it records what arrives. Against PX4 SITL: a
listener on PX4's GCS link (18570 + instance, ``Px4Sitl.ground_station``) receives what PX4
forwards from the companion's link (both links are started with ``-f``, MAV_x_FORWARD), with
the companion's own system and component ids, not PX4's.
"""

from __future__ import annotations

import pytest

from .conftest import fly
from .harness import MockPx4Process, wait_until

INFO, NOTICE = 6, 5


def _heard(autopilot, gcs) -> list[dict]:
    if isinstance(autopilot, MockPx4Process):
        return autopilot.status()["statustexts_received"]
    return list(gcs.texts)


def _text_starting(autopilot, gcs, prefix: str) -> dict:
    """The first STATUSTEXT heard that starts with ``prefix``, waited for up to 10 s."""

    def found() -> dict | None:
        return next((t for t in _heard(autopilot, gcs) if t["text"].startswith(prefix)), None)

    wait_until(lambda: found() is not None, 10, f"{prefix!r} at the ground station")
    return found()


def test_engage_and_yield_reach_the_pilots_ground_station(autopilot, start_app):
    gcs = None if isinstance(autopilot, MockPx4Process) else autopilot.ground_station()
    try:
        app = fly(autopilot, start_app)
        engaged = _text_starting(autopilot, gcs, "CBF: engaged")
        assert engaged["severity"] == INFO
        assert engaged["text"] == "CBF: engaged, safety filter flying"
        if gcs is not None:
            # From the companion (MAVSDK's companion-computer ids), forwarded by PX4: PX4's
            # own messages come from component 1.
            assert engaged["source"][1] != 1, engaged
        autopilot.fault("kick_offboard")  # the pilot's mode switch
        wait_until(lambda: app.status()["state"] == "yielded", 10, "the app to yield")
        yielded = _text_starting(autopilot, gcs, "CBF: yielded")
        assert yielded["severity"] == NOTICE
        assert yielded["text"].startswith("CBF: yielded to PX4 (")
        ours = [t for t in _heard(autopilot, gcs) if t["text"].startswith("CBF: ")]
        assert len(ours) <= 6, ours  # rate-limited: no flood on the telemetry link
    finally:
        if gcs is not None:
            gcs.close()


@pytest.mark.parametrize("autopilot", ["mock"], indirect=True)
def test_hold_and_its_reason_reach_the_ground_station(autopilot, start_app):
    app = fly(autopilot, start_app)
    autopilot.fault("freeze_odometry")
    wait_until(lambda: app.status()["state"] == "holding", 5, "the app to hold")
    hold = _text_starting(autopilot, None, "CBF: Hold")
    assert hold["severity"] == 2  # CRITICAL: QGroundControl pops it up
    assert "odometry" in hold["text"]
