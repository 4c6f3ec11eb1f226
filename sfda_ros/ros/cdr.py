"""Read a robot pose straight from its serialized bytes (the fleet bridge's raw pose readers).

A fleet of 64 robots publishing odometry at 10 Hz sends the bridge 640 messages a second. Taken
as Python messages, each one builds about a dozen objects (header, pose, twist, quaternions,
two 36-float covariances) that the bridge then reads three fields of: in a profile of
`benchmarks/bench_fleet.py --robots 64` the bridge spent most of its time in rclpy's
`take_message`. A raw subscription hands over the CDR bytes instead, and `pose_from_cdr`
reads the frame id and the position's x and y from them with `struct` at the offsets the
encoding fixes.

Layouts (ROS 2 messages are final types, so DDS sends them as plain CDR): after the 4-byte
encapsulation header come header.stamp (int32 sec, uint32 nanosec), header.frame_id (uint32
length counting the terminating NUL, then the bytes), for nav_msgs/Odometry child_frame_id
(the same), then pose.pose.position (three float64). XCDR1 (encapsulation 0x0000 big /
0x0001 little endian) aligns a float64 to 8 bytes, XCDR2 (0x0006 / 0x0007) to 4; alignment
counts from the first byte after the encapsulation header. Any other encapsulation (a
parameter list, a delimited type) raises UnknownEncoding: the caller deserializes those with
rclpy.
"""

from __future__ import annotations

import struct

ENCAPSULATIONS = {0x0000: ('>', 8), 0x0001: ('<', 8), 0x0006: ('>', 4), 0x0007: ('<', 4)}
"""Encapsulation id -> (struct byte order, alignment of a float64)."""
HEADER = 4
"""Bytes of the encapsulation header (id uint16 big endian, options uint16)."""


class CdrError(ValueError):
    """Bytes that are not a pose message of the expected type (truncated, a bad string)."""


class UnknownEncoding(CdrError):
    """An encapsulation this reader does not parse; deserialize the message instead."""


def _align(offset: int, size: int) -> int:
    body = offset - HEADER
    return offset + (-body % size)


def _string(data, offset: int, order: str) -> tuple[str, int]:
    """(the CDR string at `offset` (4-aligned), the offset after it)."""
    offset = _align(offset, 4)
    (length,) = struct.unpack_from(order + 'I', data, offset)
    offset += 4
    if length == 0 or offset + length > len(data):
        raise CdrError(f'string of {length} bytes at offset {offset} in a {len(data)}-byte '
                       'message')
    text = bytes(data[offset:offset + length - 1]).decode('utf-8', errors='replace')
    return text, offset + length


def pose_from_cdr(data, child_frame: bool) -> tuple[str, float, float]:
    """(header.frame_id, pose.pose.position.x, .y) of a serialized pose message.

    Args:
        data: the serialized message (bytes, bytearray or memoryview), as a raw subscription
            delivers it.
        child_frame: True for nav_msgs/Odometry (a child_frame_id follows the header), False
            for geometry_msgs/PoseWithCovarianceStamped.
    Raises:
        UnknownEncoding: an encapsulation other than plain XCDR1 / XCDR2.
        CdrError: bytes too short for the message, or a malformed string.
    """
    if len(data) < HEADER + 12:
        raise CdrError(f'{len(data)} bytes: too short for a pose message')
    kind = (data[0] << 8) | data[1]
    if kind not in ENCAPSULATIONS:
        raise UnknownEncoding(f'encapsulation 0x{kind:04x}')
    order, float_align = ENCAPSULATIONS[kind]
    try:
        frame_id, offset = _string(data, HEADER + 8, order)      # after stamp (8 bytes)
        if child_frame:
            _, offset = _string(data, offset, order)
        offset = _align(offset, float_align)
        x, y = struct.unpack_from(order + 'dd', data, offset)
    except struct.error as exc:
        raise CdrError(f'{len(data)} bytes: {exc}') from exc
    return frame_id, x, y
