"""The setpoint frame built in one pass (mavwire.setpoint_frame) against pymavlink's own
`set_position_target_local_ned_send`: the same bytes, sequence and signing state."""

from __future__ import annotations

import io

import pytest
from pymavlink.dialects.v20 import common as mavlink

from mavwire import setpoint_frame
from mavwire.signing import LinkSigning

KEY = bytes(range(1, 33))
CASES = [  # time_boot_ms, target, frame, type_mask, x y z vx vy vz afx afy afz yaw yaw_rate
    (123456, 1, 1, 2363, [1.5, -2.25, -10.0, 0.5, 0.0, -0.1, 0.2, -0.3, 0.0, 0.0, 0.0]),
    (0xFFFFFFFF, 2, 1, 3072, [1e6, -1e-6, 3.4e38, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.57, -0.5]),
    # frame 0 and zeros at the end: MAVLink 2 cuts the payload's trailing zero bytes
    (7, 1, 0, 0, [0.0] * 11),
    (7, 0, 0, 0, [0.0] * 11),  # all zero: one byte kept
]


def _mav(signed: bool, seq: int) -> tuple[mavlink.MAVLink, io.BytesIO]:
    out = io.BytesIO()
    mav = mavlink.MAVLink(out, 245, 191)
    mav.seq = seq
    if signed:
        LinkSigning(KEY).sign_outgoing(mav, link_id=3)
        mav.signing.timestamp = 1_000_000
    return mav, out


@pytest.mark.parametrize("signed", [False, True])
@pytest.mark.parametrize("seq", [0, 254, 255])
def test_frame_is_pymavlinks_byte_for_byte(signed: bool, seq: int) -> None:
    for t_ms, target, frame_id, mask, values in CASES:
        ref, ref_out = _mav(signed, seq)
        ref.set_position_target_local_ned_send(t_ms, target, 1, frame_id, mask, *values)
        ours, our_out = _mav(signed, seq)
        frame = setpoint_frame.encode(ours, t_ms, target, 1, frame_id, mask, values)
        setpoint_frame.send(ours, frame)
        assert our_out.getvalue() == ref_out.getvalue()
        assert (ours.seq, ours.total_packets_sent, ours.total_bytes_sent) == (
            ref.seq, ref.total_packets_sent, ref.total_bytes_sent,
        )  # fmt: skip
        assert ours.signing.timestamp == ref.signing.timestamp


def test_frame_decodes_to_the_fields_sent() -> None:
    """pymavlink's parser (as PX4's would) takes the frame whole, CRC and signature."""
    mav, _ = _mav(True, 9)
    values = [1.5, -2.25, -10.0, 0.5, 0.0, -0.1, 0.2, -0.3, 0.0, 0.25, 0.0]
    frame = setpoint_frame.encode(mav, 4242, 1, 1, 1, 3072, values)
    rx = mavlink.MAVLink(io.BytesIO(), 1, 1)
    rx.signing.secret_key, rx.signing.sign_outgoing = KEY, False
    msg = rx.parse_char(frame)
    assert msg is not None and msg.get_type() == setpoint_frame.MSG_NAME
    assert msg.get_signed() and msg.time_boot_ms == 4242 and msg.type_mask == 3072
    got = [msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz, msg.yaw]
    assert got == pytest.approx(values[:10], abs=1e-6)
    bad = bytearray(frame)
    bad[12] ^= 0x01  # one payload bit: the CRC refuses it
    with pytest.raises(mavlink.MAVError, match="invalid MAVLink CRC"):
        mavlink.MAVLink(io.BytesIO(), 1, 1).parse_char(bytes(bad))
