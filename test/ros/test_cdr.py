"""The fleet bridge's raw pose reader against rclpy's own serializer (no rclpy.init)."""

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.serialization import serialize_message

from sfda_ros.ros.cdr import CdrError, pose_array_from_cdr, pose_array_to_cdr, pose_from_cdr
from sfda_ros.ros.cdr import UnknownEncoding


def odometry(frame, child, x, y):
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = frame, child
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1234, 567
    msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = x, y, 9.0
    msg.pose.pose.orientation.w = 1.0
    msg.twist.twist.linear.x = 0.5
    return msg


def amcl(frame, x, y):
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = frame
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.covariance[0] = 0.25
    return msg


# Every frame-id length modulo 8, so each alignment of the position is met.
FRAMES = ['', 'm', 'ma', 'map', 'odom', 'world', 'robot_', 'robot_7', 'base_link', 'x' * 17]


@pytest.mark.parametrize('frame', FRAMES)
@pytest.mark.parametrize('child', ['', 'base_link', 'r3/base_footprint'])
def test_odometry_pose_reads_as_rclpy_wrote_it(frame, child):
    data = serialize_message(odometry(frame, child, 12.25, -3.5))
    assert pose_from_cdr(data, child_frame=True) == (frame, 12.25, -3.5)
    assert pose_from_cdr(memoryview(data), child_frame=True) == (frame, 12.25, -3.5)


@pytest.mark.parametrize('frame', FRAMES)
def test_amcl_pose_reads_as_rclpy_wrote_it(frame):
    data = serialize_message(amcl(frame, -0.125, 48.0))
    assert pose_from_cdr(data, child_frame=False) == (frame, -0.125, 48.0)


def test_big_endian_and_xcdr2_encodings_read_the_same():
    import struct

    def body(order, pad):
        # stamp, frame 'map', child 'bcde' (ends at byte 25 of the body), pad, then x, y
        return (struct.pack(order + 'iI', 1, 2) + struct.pack(order + 'I', 4) + b'map\0'
                + struct.pack(order + 'I', 5) + b'bcde\0' + b'\0' * pad
                + struct.pack(order + 'dd', 1.5, 2.5))
    # XCDR2 aligns a float64 to 4 (x at 28), XCDR1 to 8 (x at 32)
    assert pose_from_cdr(b'\x00\x06\x00\x00' + body('>', 3), True) == ('map', 1.5, 2.5)
    assert pose_from_cdr(b'\x00\x07\x00\x00' + body('<', 3), True) == ('map', 1.5, 2.5)
    assert pose_from_cdr(b'\x00\x00\x00\x00' + body('>', 7), True) == ('map', 1.5, 2.5)
    assert pose_from_cdr(b'\x00\x01\x00\x00' + body('<', 7), True) == ('map', 1.5, 2.5)


def test_bytes_that_are_not_a_pose_raise_a_clear_error():
    data = serialize_message(odometry('map', 'base_link', 1.0, 2.0))
    with pytest.raises(CdrError, match='too short'):
        pose_from_cdr(data[:10], child_frame=True)
    with pytest.raises(CdrError):
        pose_from_cdr(data[:30], child_frame=True)            # cut inside the strings
    with pytest.raises(UnknownEncoding, match='0x0003'):
        pose_from_cdr(b'\x00\x03' + data[2:], child_frame=True)   # a parameter list
    broken = bytearray(data)
    broken[12:16] = (10 ** 6).to_bytes(4, 'little')          # frame_id length past the end
    with pytest.raises(CdrError, match='string'):
        pose_from_cdr(bytes(broken), child_frame=True)


def pose_array(frame, xy):
    from geometry_msgs.msg import Pose, PoseArray
    msg = PoseArray()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1234, 567
    for x, y in xy:
        pose = Pose()
        pose.position.x, pose.position.y = float(x), float(y)
        pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


@pytest.mark.parametrize('frame', FRAMES)
@pytest.mark.parametrize('n', [0, 1, 3, 64])
def test_a_pose_array_writes_and_reads_as_rclpy_does(frame, n):
    import numpy as np
    from geometry_msgs.msg import PoseArray
    from rclpy.serialization import deserialize_message
    xy = np.random.default_rng(n).uniform(-5.0, 30.0, (n, 2))
    msg = pose_array(frame, xy)
    data = serialize_message(msg)
    sec, nanosec, frame_id, got = pose_array_from_cdr(data)
    assert (sec, nanosec, frame_id) == (1234, 567, frame) and np.array_equal(got, xy)
    mine = pose_array_to_cdr(1234, 567, frame, xy)
    # rclpy leaves its padding bytes as they were: the same length, the same message
    assert len(mine) == len(data) and deserialize_message(mine, PoseArray) == msg


def test_a_pose_array_in_the_other_encodings_and_bad_bytes():
    import struct
    import numpy as np

    def body(order, pad):
        # stamp, frame 'map', the count (ends at byte 20 of the body), pad, two poses
        poses = [1.5, 2.5, 0, 0, 0, 0, 1, -3.0, 4.0, 0, 0, 0, 0, 1]
        return (struct.pack(order + 'iI', 1, 2) + struct.pack(order + 'I', 4) + b'map\0'
                + struct.pack(order + 'I', 2) + b'\0' * pad
                + struct.pack(order + '14d', *poses))
    want = np.array([[1.5, 2.5], [-3.0, 4.0]])
    for header, order, pad in ((b'\x00\x06\x00\x00', '>', 0), (b'\x00\x07\x00\x00', '<', 0),
                               (b'\x00\x00\x00\x00', '>', 4), (b'\x00\x01\x00\x00', '<', 4)):
        sec, nanosec, frame, got = pose_array_from_cdr(header + body(order, pad))
        assert (sec, nanosec, frame) == (1, 2, 'map') and np.array_equal(got, want)
    data = pose_array_to_cdr(1, 2, 'map', want)
    with pytest.raises(CdrError, match='2 poses announced'):
        pose_array_from_cdr(data[:-8])
    with pytest.raises(CdrError, match='too short'):
        pose_array_from_cdr(data[:12])
    with pytest.raises(UnknownEncoding, match='0x0003'):
        pose_array_from_cdr(b'\x00\x03' + data[2:])
