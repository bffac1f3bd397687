"""ATTITUDE_TARGET's thrust as the PX4 edge reads it (MAVSDK's mavlink_direct JSON)."""

from __future__ import annotations

import json

from companion.edges.px4_messages import px4_thrust_from_json


def test_the_thrust_of_an_attitude_target_is_read_and_nonsense_refused() -> None:
    # Fields as PX4 SITL sent them on its API link (measured; 10 Hz).
    fields = {"time_boot_ms": 19232, "type_mask": 0, "q": [1.0, 0.0, 0.0, -0.0048],
              "body_roll_rate": -0.013, "body_pitch_rate": -0.004, "body_yaw_rate": 0.0,
              "thrust": 0.52}  # fmt: skip
    assert px4_thrust_from_json(json.dumps(fields), 3.5) == (3.5, 0.52)
    for bad in ("", "{", json.dumps({**fields, "thrust": "x"}), json.dumps({"q": []}),
                json.dumps({**fields, "thrust": 1.5}), json.dumps({**fields, "thrust": -0.1}),
                '{"thrust": NaN}'):  # fmt: skip
        assert px4_thrust_from_json(bad, 1.0) is None
