"""MAVLink 2 frames are found in a datagram as the wire tap reads them."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav

from companion.bench.wire_tap import MSG_ODOMETRY, MSG_SET_ATTITUDE_TARGET, mavlink2_frames


def test_frames_of_a_datagram():
    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    odo = m.odometry_encode(1, 1, 8, 0, 0, -1, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, [0] * 21,
                            [0] * 21, 0, 0, 100).pack(m)  # fmt: skip
    sp = m.set_attitude_target_encode(5, 1, 1, 7, [1, 0, 0, 0], 0.1, -0.2, 0.0, 0.5).pack(m)
    frames = list(mavlink2_frames(odo + sp))
    assert [msg_id for msg_id, _ in frames] == [MSG_ODOMETRY, MSG_SET_ATTITUDE_TARGET]
    body = frames[1][1].ljust(40, b"\0")
    import struct

    assert struct.unpack("<4f", body[20:36]) == (
        struct.unpack("<f", struct.pack("<f", 0.1))[0],
        struct.unpack("<f", struct.pack("<f", -0.2))[0],
        0.0,
        0.5,
    )
