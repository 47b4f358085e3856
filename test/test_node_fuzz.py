"""
Fuzz the node: seconds of malformed and random messages, then one good pair.

The node runs in-process (an exception escaping a callback would surface in
``spin_once`` and fail the test) on real rclpy and Fast DDS. Every message
published is waited for until the node has counted it, so the books must
balance exactly: messages received == messages published == the sum of the
outcome counters, and answers counted == answers received. No output may hold
a NaN or an infinity.
"""

import math
import os
import time
import uuid

from geometry_msgs.msg import Pose, PoseArray
from grasp_friction_node.messages import point_cloud2_data, point_cloud2_fields
from grasp_friction_node.node import EXECUTORS, GraspFrictionNode
from grasp_friction_node.pipeline import OUTCOMES
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2, PointField
from test_node import assert_answer, Client, expected, NG, PG, point_cloud, pose_array
from test_node import wrench_array, wrench_msg

#: This module's ROS domain (101..200), not the one of test_node.
DOMAIN = 101 + (os.getpid() * 7 + 50) % 100
SECONDS = 2.5      # of fuzzing per contacts type
NASTY = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324, 1e-30]


def number(rng):
    """Return a float: mostly ordinary, sometimes NaN, inf, huge, tiny or zero."""
    r = rng.random()
    if r < 0.15:
        return NASTY[rng.integers(len(NASTY))]
    if r < 0.25:
        return float(rng.integers(-2, 3))
    return float(rng.normal(0, 1.0 if r < 0.8 else 1e3))


def header(rng, msg):
    """Give ``msg`` a random (sometimes out-of-range) stamp and frame."""
    msg.header.frame_id = ['object', 'object', 'object', 'tool0', '', 'ö/x'][rng.integers(6)]
    if rng.random() < 0.7:
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1, int(rng.integers(0, 10**9))
    else:
        msg.header.stamp.sec = int(rng.integers(-2**31, 2**31))
        msg.header.stamp.nanosec = int(rng.integers(0, 2**32))
    return msg


def random_pose_array(rng):
    """Make a PoseArray: random count, values and quaternions; sometimes a good one."""
    if rng.random() < 0.2:
        points = PG + rng.normal(0, 0.003, (3, 3))
        return header(rng, pose_array(points, NG + rng.normal(0, 0.1, (3, 3))))
    msg = PoseArray()
    for _ in range([3, 3, 3, 0, 1, 2, 4, 7][rng.integers(8)]):
        pose = Pose()
        p, q = pose.position, pose.orientation
        p.x, p.y, p.z = number(rng), number(rng), number(rng)
        q.x, q.y, q.z, q.w = number(rng), number(rng), number(rng), number(rng)
        msg.poses.append(pose)
    if len(msg.poses) == 3 and rng.random() < 0.3:   # coincident / collinear
        msg.poses[2].position = msg.poses[int(rng.integers(2))].position
    return header(rng, msg)


def random_cloud(rng):
    """Make a PointCloud2: broken tables, steps, sizes, byte orders and data."""
    if rng.random() < 0.2:
        return header(rng, point_cloud(PG + rng.normal(0, 0.003, (3, 3)), NG,
                                       layout=['pcl', 'packed'][rng.integers(2)]))
    layout = ['pcl', 'packed'][rng.integers(2)]
    fields, step = point_cloud2_fields(layout)
    table = [PointField(name=n, offset=o, datatype=d, count=1) for n, o, d in fields]
    r = rng.random()
    if r < 0.2:
        del table[rng.integers(len(table))]
    elif r < 0.35:
        table[rng.integers(len(table))].datatype = int(rng.integers(0, 10))
    elif r < 0.5:
        table[rng.integers(len(table))].offset = int(rng.integers(0, 200))
    elif r < 0.6:
        table.append(PointField(name='x', offset=0, datatype=7, count=1))
    width = [3, 3, 3, 0, 1, 4, 1000][rng.integers(7)]
    height = [1, 1, 1, 0, 3, 2][rng.integers(6)]
    if rng.random() < 0.5:
        with np.errstate(over='ignore'):   # 1e308 becomes inf in float32, on purpose
            data = point_cloud2_data(rng.normal(0, 0.05, (3, 3)),
                                     [[number(rng) for _ in range(3)] for _ in range(3)], layout)
    else:
        data = rng.bytes(int(rng.integers(0, 400)))
    if rng.random() < 0.3:
        data = data[:int(rng.integers(0, len(data) + 1))]
    msg = PointCloud2(height=height, width=width, fields=table,
                      is_bigendian=bool(rng.random() < 0.2),
                      point_step=[step, step, 0, 4, int(rng.integers(0, 100))][rng.integers(5)],
                      row_step=int(rng.integers(0, 300)), is_dense=True, data=data)
    return header(rng, msg)


def random_wrench(rng):
    """Make a WrenchStamped: mostly moderate loads, sometimes non-finite or huge."""
    if rng.random() < 0.5:
        w = np.concatenate([rng.normal(0, 3, 3), rng.normal(0, 0.05, 3)])
    else:
        w = [number(rng) for _ in range(6)]
    return header(rng, wrench_msg(w))


@pytest.fixture
def context():
    """Give the test its own initialised rclpy Context on this module's domain."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize('executor', EXECUTORS)
@pytest.mark.parametrize('contacts_type', ['pose_array', 'point_cloud2'])
def test_fuzz_then_a_good_pair(context, contacts_type, executor):
    namespace = f'/f{uuid.uuid4().hex[:10]}'
    cls = PointCloud2 if contacts_type == 'point_cloud2' else PoseArray
    node = GraspFrictionNode(context=context, namespace=namespace, parameter_overrides=[
        Parameter('contacts_type', value=contacts_type),
        Parameter('stamp_tolerance', value=0.5),
        Parameter('markers_rate', value=1000.0),
        Parameter('diagnostics_rate', value=50.0)])
    client = Client(context, namespace, cls, executor=executor)
    client.executor.add_node(node)
    c = node.pipeline.counters
    rng = np.random.default_rng(20240 + len(contacts_type))
    make_contacts = random_cloud if cls is PointCloud2 else random_pose_array
    try:
        client.wait_for_graph()
        outputs = [node._pub_forces, node._pub_markers] + node._pub_friction
        assert client.spin_until(lambda: all(p.get_subscription_count() for p in outputs))
        published = 0
        end = time.monotonic() + SECONDS
        while time.monotonic() < end:
            if rng.random() < 0.4:
                client.pub_contacts.publish(make_contacts(rng))
            else:
                client.pub_wrench.publish(random_wrench(rng))
            published += 1
            assert client.spin_until(
                lambda: c.received_contacts + c.received_wrench == published, 10.0)

        # every answer so far has arrived on every output, none lost
        def drained():
            return all(len(out) == c.answered for out in [client.forces] + client.friction)

        assert client.spin_until(drained)
        # the node is alive and answers a good pair correctly
        load = np.array([0.1, -0.3, -2.5, 0.01, 0.0, -0.01])
        client.pub_contacts.publish(pose_array(PG, NG) if cls is PoseArray
                                    else point_cloud(PG, NG))
        assert client.spin_until(lambda: c.received_contacts + c.received_wrench > published
                                 and drained())
        forces, friction, header_ = client.answer(wrench=wrench_msg(load))
        ref = (expected(PG, NG, load) if cls is PoseArray
               else expected(np.float32(PG), np.float32(NG), load, via_pose_array=False))
        assert_answer(forces, friction, ref)
        assert header_.frame_id == 'object'
        client.spin_for(0.3)

        received = c.received_contacts + c.received_wrench
        assert received == published + 2
        assert received == sum(getattr(c, k) for k in OUTCOMES)
        assert c.answered == len(client.forces)
        assert all(len(f) == c.answered for f in client.friction)
        assert c.invalid > 0 and c.answered > 1 and node.node_errors == 0
        for msg in client.forces:
            assert np.isfinite(msg.data).all()
        for per_finger in client.friction:
            for msg in per_finger:
                assert np.isfinite(wrench_array(msg)).all()
        for array in client.markers:
            for m in array.markers:
                xyz = [(q.x, q.y, q.z) for q in m.points] + [(m.scale.x, m.scale.y, 0.0)]
                assert np.isfinite(xyz).all()
        assert client.diagnostics, 'no diagnostics during the fuzz'
    finally:
        client.destroy()
        node.destroy_node()
