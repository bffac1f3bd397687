from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.teleop.message import TeleopDecodeError, TeleopMessage, decode_teleop


def test_round_trip() -> None:
    m = TeleopMessage((1.0, -0.5, 0.2), 0.3, "ned", True, 7)
    assert decode_teleop(m.encode()) == m


@pytest.mark.parametrize(
    ("payload", "why"),
    [
        (b"", "not JSON"),
        (b"[1, 2]", "JSON object"),
        (b'{"velocity_m_s": [1, 2]}', "3 numbers"),
        (b'{"velocity_m_s": [1, 2, NaN]}', "finite"),
        (b'{"velocity_m_s": [1e9, 0, 0]}', "within"),
        (b'{"velocity_m_s": [true, 0, 0]}', "number"),
        (b'{"velocity_m_s": [0, 0, 0], "frame": "enu"}', "frame"),
        (b'{"velocity_m_s": [0, 0, 0], "enable": 1}', "enable"),
        (b'{"velocity_m_s": [0, 0, 0], "arm": true}', "unknown fields"),
        (b'{"velocity_m_s": [0, 0, 0], "yaw_rate_rad_s": 100}', "within"),
        (b'{"velocity_m_s": [0, 0, 0], "yaw_rate_rad_s": 1' + b"0" * 400 + b"}", "within"),
        (b"x" * 2000, "bytes"),
    ],
)
def test_refusals_name_the_problem(payload: bytes, why: str) -> None:
    with pytest.raises(TeleopDecodeError, match=why):
        decode_teleop(payload)


@given(st.binary(max_size=300))
def test_any_bytes_decode_or_are_refused_cleanly(payload: bytes) -> None:
    try:
        m = decode_teleop(payload)
    except TeleopDecodeError:
        return
    assert all(abs(v) <= 20 for v in m.velocity_m_s)


@given(
    st.dictionaries(
        st.sampled_from(["seq", "frame", "velocity_m_s", "yaw_rate_rad_s", "enable"]),
        st.one_of(
            st.none(),
            st.booleans(),
            st.integers(),
            st.floats(allow_nan=True, allow_infinity=True),
            st.text(max_size=5),
            st.lists(st.floats(allow_nan=True), max_size=4),
        ),
    )
)
def test_any_json_object_decodes_or_is_refused_cleanly(data: dict) -> None:
    try:
        m = decode_teleop(json.dumps(data).encode())
    except TeleopDecodeError:
        return
    assert len(m.velocity_m_s) == 3
    assert m.frame in ("ned", "heading")


def test_json_nested_deeper_than_python_recurses_is_refused_cleanly() -> None:
    payload = b"[" * 1000 + b"]" * 23  # 1023 bytes: under the size limit (issue 13, item 3)
    assert len(payload) < 1024
    with pytest.raises(TeleopDecodeError, match="nested too deep"):
        decode_teleop(payload)
