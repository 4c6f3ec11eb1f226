"""Robot poses and the team's PoseArray straight from and to their serialized bytes.

`pose_from_cdr`: the fleet bridge's raw pose readers.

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

`pose_array_to_cdr` / `pose_array_from_cdr`: /agents/poses (geometry_msgs/PoseArray) of a fleet
of 64 without a Python Pose per robot. Built and serialized by rclpy, one such state cost the
bridge 0.56 ms and each composed policy process 0.69 ms to take and convert (2026-12-22,
measured beside an evaluation); numpy reads and writes the 7 float64 of each pose at once.
Layout: header (as above), then the sequence length (uint32, 4-aligned) and per pose its
position (x, y, z) and orientation (x, y, z, w), float64 each, the first aligned as above.
"""

from __future__ import annotations

import struct

import numpy as np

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


def _encapsulation(data, body: int, what: str) -> tuple[str, int]:
    """(struct byte order, float64 alignment) of serialized bytes at least `body` bytes past
    the encapsulation header; CdrError if shorter, UnknownEncoding for another encoding."""
    if len(data) < HEADER + body:
        raise CdrError(f'{len(data)} bytes: too short for {what}')
    kind = (data[0] << 8) | data[1]
    if kind not in ENCAPSULATIONS:
        raise UnknownEncoding(f'encapsulation 0x{kind:04x}')
    return ENCAPSULATIONS[kind]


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
    order, float_align = _encapsulation(data, 12, 'a pose message')
    try:
        frame_id, offset = _string(data, HEADER + 8, order)      # after stamp (8 bytes)
        if child_frame:
            _, offset = _string(data, offset, order)
        offset = _align(offset, float_align)
        x, y = struct.unpack_from(order + 'dd', data, offset)
    except struct.error as exc:
        raise CdrError(f'{len(data)} bytes: {exc}') from exc
    return frame_id, x, y


POSE_FLOATS = 7
"""float64 per geometry_msgs/Pose: position x, y, z, orientation x, y, z, w."""


def pose_array_to_cdr(sec: int, nanosec: int, frame_id: str, xy) -> bytes:
    """A geometry_msgs/PoseArray as rclpy serializes it (XCDR1, little endian): stamped
    (sec, nanosec) in `frame_id`, one pose per row of xy (N, 2) float64 at (x, y, 0) with the
    identity orientation. rclpy's Publisher.publish takes the bytes as they are."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    name = frame_id.encode('utf-8') + b'\0'
    out = bytearray(b'\x00\x01\x00\x00')
    out += struct.pack('<iII', int(sec), int(nanosec), len(name)) + name
    out += bytes(_align(len(out), 4) - len(out))
    out += struct.pack('<I', len(xy))
    if len(xy):
        out += bytes(_align(len(out), 8) - len(out))
    poses = np.zeros((len(xy), POSE_FLOATS), dtype='<f8')
    poses[:, :2] = xy
    poses[:, 6] = 1.0
    return bytes(out) + poses.tobytes()


def pose_array_from_cdr(data) -> tuple[int, int, str, np.ndarray]:
    """(stamp sec, nanosec, header.frame_id, positions (N, 2) float64 x, y) of a serialized
    geometry_msgs/PoseArray.

    Raises:
        UnknownEncoding: an encapsulation other than plain XCDR1 / XCDR2.
        CdrError: bytes too short for the poses they announce, or a malformed string.
    """
    order, float_align = _encapsulation(data, 16, 'a PoseArray')
    try:
        sec, nanosec = struct.unpack_from(order + 'iI', data, HEADER)
        frame_id, offset = _string(data, HEADER + 8, order)
        offset = _align(offset, 4)
        (count,) = struct.unpack_from(order + 'I', data, offset)
    except struct.error as exc:
        raise CdrError(f'{len(data)} bytes: {exc}') from exc
    offset = _align(offset + 4, float_align) if count else offset + 4
    if offset + count * POSE_FLOATS * 8 > len(data):
        raise CdrError(f'{count} poses announced in a {len(data)}-byte message')
    poses = np.frombuffer(data, dtype=order + 'f8', count=count * POSE_FLOATS, offset=offset)
    return sec, nanosec, frame_id, poses.reshape(count, POSE_FLOATS)[:, :2].astype(np.float64)
