"""Message conversion on rclpy and rosbags messages alike (no ROS graph needed)."""

import math

from builtin_interfaces.msg import Time as RosTime
from geometry_msgs.msg import Pose, PoseArray, WrenchStamped
from grasp_friction_node.messages import build_header, build_normal_forces
from grasp_friction_node.messages import build_wrench_stamped, contacts_from_point_cloud2
from grasp_friction_node.messages import contacts_from_pose_array, friction_cone_triangles
from grasp_friction_node.messages import MessageError, MessageTypes, normal_forces_layout
from grasp_friction_node.messages import ns_to_sec_nanosec, point_cloud2_data
from grasp_friction_node.messages import point_cloud2_fields, quaternion_z_axis
from grasp_friction_node.messages import slip_colour, stamp_to_ns, wrench_from_msg
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Float64MultiArray

TS = get_typestore(Stores.ROS2_JAZZY)
RB = TS.types
POINTS = np.array([[0.1, 0.0, 0.02], [-0.05, 0.0866, 0.0], [-0.05, -0.0866, -0.01]])
NORMALS = np.array([[-1.0, 0.0, 0.0], [0.5, -0.866, 0.0], [0.5, 0.866, 0.1]])


def quat_rotate(q, v):
    """Rotate ``v`` by unit quaternion ``q = (x, y, z, w)`` as ``q v q*`` (independent path)."""
    x, y, z, w = q

    def mul(a, b):
        ax, ay, az, aw = a
        bx, by, bz, bw = b
        return (aw * bx + ax * bw + ay * bz - az * by,
                aw * by - ax * bz + ay * bw + az * bx,
                aw * bz + ax * by - ay * bx + az * bw,
                aw * bw - ax * bx - ay * by - az * bz)
    r = mul(mul(q, (*v, 0.0)), (-x, -y, -z, w))
    return np.array(r[:3])


def quaternion_for_z(n):
    """Return a unit quaternion (x, y, z, w) whose z axis is unit ``n`` (shortest arc)."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ n)
    if c < -1 + 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    axis = np.cross(z, n)
    w = math.sqrt((1 + c) / 2)
    xyz = axis / (2 * w)
    return (*xyz, w)


def header_kwargs(flavour, stamp_ns=1_500_000_123, frame='object'):
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    if flavour == 'rclpy':
        from std_msgs.msg import Header
        return Header(stamp=RosTime(sec=sec, nanosec=nanosec), frame_id=frame)
    return RB['std_msgs/msg/Header'](stamp=RB['builtin_interfaces/msg/Time'](
        sec=sec, nanosec=nanosec), frame_id=frame)


def make_pose_array(flavour, points, normals, stamp_ns=1_500_000_123, frame='object'):
    """Make a PoseArray whose orientations have ``normals`` as z axes, rclpy or rosbags."""
    header = header_kwargs(flavour, stamp_ns, frame)
    if flavour == 'rclpy':
        msg = PoseArray(header=header)
        for p, n in zip(points, normals):
            pose = Pose()
            pose.position.x, pose.position.y, pose.position.z = map(float, p)
            q = quaternion_for_z(n)
            (pose.orientation.x, pose.orientation.y, pose.orientation.z,
             pose.orientation.w) = map(float, q)
            msg.poses.append(pose)
        return msg
    poses = []
    for p, n in zip(points, normals):
        q = quaternion_for_z(n)
        poses.append(RB['geometry_msgs/msg/Pose'](
            position=RB['geometry_msgs/msg/Point'](*map(float, p)),
            orientation=RB['geometry_msgs/msg/Quaternion'](*map(float, q))))
    return RB['geometry_msgs/msg/PoseArray'](header=header, poses=poses)


def make_cloud(flavour, points, normals, layout='packed', dtype='<f4', fields=None,
               data=None, width=None, height=1, row_step=None):
    """Make a contacts PointCloud2, rclpy or rosbags; any field table / data may be overridden."""
    table, step = point_cloud2_fields(layout, dtype)
    table = table if fields is None else fields
    buf = point_cloud2_data(points, normals, layout, dtype) if data is None else data
    width = len(points) // height if width is None else width
    row_step = width * step if row_step is None else row_step
    header = header_kwargs(flavour)
    big = dtype.startswith('>')
    if flavour == 'rclpy':
        return PointCloud2(
            header=header, height=height, width=width, is_bigendian=big, point_step=step,
            row_step=row_step, is_dense=True, data=buf,
            fields=[PointField(name=n, offset=o, datatype=d, count=1) for n, o, d in table])
    return RB['sensor_msgs/msg/PointCloud2'](
        header=header, height=height, width=width, is_bigendian=big, point_step=step,
        row_step=row_step, is_dense=True, data=np.frombuffer(buf, np.uint8),
        fields=[RB['sensor_msgs/msg/PointField'](name=n, offset=o, datatype=d, count=1)
                for n, o, d in table])


def make_wrench(flavour, w, stamp_ns=7, frame='object'):
    header = header_kwargs(flavour, stamp_ns, frame)
    if flavour == 'rclpy':
        msg = WrenchStamped(header=header)
        f, m = msg.wrench.force, msg.wrench.torque
        f.x, f.y, f.z, m.x, m.y, m.z = map(float, w)
        return msg
    V = RB['geometry_msgs/msg/Vector3']
    return RB['geometry_msgs/msg/WrenchStamped'](header=header, wrench=RB[
        'geometry_msgs/msg/Wrench'](force=V(*map(float, w[:3])), torque=V(*map(float, w[3:]))))


FLAVOURS = pytest.mark.parametrize('flavour', ['rclpy', 'rosbags'])
unit_quaternions = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda q: sum(v * v for v in q) > 1e-3)


# -- stamps and quaternions ----------------------------------------------------------

def test_stamp_round_trip():
    t = RosTime(sec=12, nanosec=345_678_901)
    assert stamp_to_ns(t) == 12_345_678_901
    assert ns_to_sec_nanosec(12_345_678_901) == (12, 345_678_901)
    assert ns_to_sec_nanosec(-1) == (-1, 999_999_999)


def test_stamp_rejects_nanosec_out_of_range():
    t = RB['builtin_interfaces/msg/Time'](sec=1, nanosec=1_000_000_000)
    with pytest.raises(MessageError, match='nanosec'):
        stamp_to_ns(t)


def test_quaternion_z_axis_by_hand():
    assert quaternion_z_axis(0, 0, 0, 1) == pytest.approx((0, 0, 1))
    h = math.sqrt(0.5)
    assert quaternion_z_axis(h, 0, 0, h) == pytest.approx((0, -1, 0))  # 90 deg about x
    assert quaternion_z_axis(0, h, 0, h) == pytest.approx((1, 0, 0))   # 90 deg about y
    assert quaternion_z_axis(1, 0, 0, 0) == pytest.approx((0, 0, -1))


@settings(max_examples=200, deadline=None)
@given(unit_quaternions, st.floats(0.1, 10))
def test_quaternion_z_axis_matches_rotation(q, scale):
    """Closed form == rotating e_z by q v q*, for any non-zero length of q."""
    n = math.sqrt(sum(v * v for v in q))
    unit = [v / n for v in q]
    expect = quat_rotate(unit, (0.0, 0.0, 1.0))
    got = quaternion_z_axis(*[v * scale for v in q])
    np.testing.assert_allclose(got, expect, atol=1e-12)


def test_quaternion_z_axis_huge_and_tiny():
    assert quaternion_z_axis(0, 0, 0, 1e300) == pytest.approx((0, 0, 1))
    h = 1e-5 * math.sqrt(0.5)
    assert quaternion_z_axis(h, 0, 0, h) == pytest.approx((0, -1, 0))


@pytest.mark.parametrize('q, match', [((0, 0, 0, 0), 'zero length'),
                                      ((1e-7, 0, 0, 0), 'zero length'),
                                      ((0, 0, math.nan, 1), 'not finite'),
                                      ((math.inf, 0, 0, 1), 'not finite')])
def test_quaternion_rejects(q, match):
    with pytest.raises(MessageError, match=match):
        quaternion_z_axis(*q)


# -- PoseArray ---------------------------------------------------------------------------

@FLAVOURS
def test_pose_array(flavour):
    c = contacts_from_pose_array(make_pose_array(flavour, POINTS, NORMALS, 5_000_000_001))
    np.testing.assert_allclose(c.points, POINTS, atol=1e-15)
    unit = NORMALS / np.linalg.norm(NORMALS, axis=1, keepdims=True)
    np.testing.assert_allclose(c.normals, unit, atol=1e-12)
    assert (c.frame_id, c.stamp_ns) == ('object', 5_000_000_001)


@FLAVOURS
@pytest.mark.parametrize('n', [0, 2, 4])
def test_pose_array_wrong_count(flavour, n):
    pts = np.resize(POINTS, (n, 3))
    msg = make_pose_array(flavour, pts, np.resize(NORMALS, (n, 3)))
    with pytest.raises(MessageError, match=f'expected 3 contacts, got {n}'):
        contacts_from_pose_array(msg)


@FLAVOURS
def test_pose_array_non_finite_and_zero_quaternion(flavour):
    msg = make_pose_array(flavour, POINTS, NORMALS)
    msg.poses[1].position.y = math.nan
    with pytest.raises(MessageError, match='position of contact 2 is not finite'):
        contacts_from_pose_array(msg)
    msg = make_pose_array(flavour, POINTS, NORMALS)
    q = msg.poses[2].orientation
    q.x = q.y = q.z = q.w = 0.0
    with pytest.raises(MessageError, match='pose 3: .*zero length'):
        contacts_from_pose_array(msg)


# -- PointCloud2 ---------------------------------------------------------------------------

@FLAVOURS
@pytest.mark.parametrize('layout, dtype', [('packed', '<f4'), ('packed', '>f4'),
                                           ('packed', '<f8'), ('packed', '>f8'),
                                           ('pcl', '<f4'), ('pcl', '>f4')])
def test_point_cloud2_layouts(flavour, layout, dtype):
    msg = make_cloud(flavour, POINTS, NORMALS, layout, dtype)
    c = contacts_from_point_cloud2(msg)
    tol = 1e-7 if dtype.endswith('4') else 0.0
    np.testing.assert_allclose(c.points, POINTS, rtol=tol, atol=tol)
    np.testing.assert_allclose(c.normals, NORMALS, rtol=tol, atol=tol)
    assert c.frame_id == 'object' and c.stamp_ns == 1_500_000_123


def test_pcl_layout_offsets():
    fields, step = point_cloud2_fields('pcl')
    assert step == 48
    assert [o for _, o, _ in fields] == [0, 4, 8, 16, 20, 24, 32]


@FLAVOURS
def test_point_cloud2_field_order_and_extra_fields(flavour):
    """Fields are found by name: shuffled table, extra field, padding between points."""
    step = 40
    offsets = {'normal_z': 0, 'x': 4, 'rgb': 8, 'y': 12, 'normal_x': 16, 'z': 24,
               'normal_y': 32}
    rec = np.zeros(3, np.dtype({'names': list(offsets), 'formats': ['<f4'] * 7,
                                'offsets': list(offsets.values()), 'itemsize': step}))
    for k, name in enumerate(['x', 'y', 'z', 'normal_x', 'normal_y', 'normal_z']):
        rec[name] = POINTS[:, k] if k < 3 else NORMALS[:, k - 3]
    rec['rgb'] = 99.0
    fields = [(n, o, 7) for n, o in offsets.items()]
    msg = make_cloud(flavour, POINTS, NORMALS, fields=fields, data=rec.tobytes())
    msg.point_step = step
    msg.row_step = 3 * step
    c = contacts_from_point_cloud2(msg)
    np.testing.assert_allclose(c.points, POINTS, rtol=1e-7)
    np.testing.assert_allclose(c.normals, NORMALS, rtol=1e-7)


@FLAVOURS
def test_point_cloud2_organised_rows(flavour):
    """Read an organised cloud: height 3, width 1, 8 bytes of padding after every row."""
    _, step = point_cloud2_fields('packed')
    rows = [point_cloud2_data(POINTS[i:i + 1], NORMALS[i:i + 1]) + b'\xff' * 8
            for i in range(3)]
    msg = make_cloud(flavour, POINTS, NORMALS, data=b''.join(rows), width=1, height=3,
                     row_step=step + 8)
    c = contacts_from_point_cloud2(msg)
    np.testing.assert_allclose(c.points, POINTS, rtol=1e-7)


@FLAVOURS
def test_point_cloud2_missing_field(flavour):
    fields, _ = point_cloud2_fields('packed')
    msg = make_cloud(flavour, POINTS, NORMALS, fields=[f for f in fields if f[0] != 'normal_y'])
    with pytest.raises(MessageError, match="missing field 'normal_y'"):
        contacts_from_point_cloud2(msg)


@FLAVOURS
def test_point_cloud2_short_data(flavour):
    data = point_cloud2_data(POINTS, NORMALS)[:-1]
    with pytest.raises(MessageError, match=f'data has {len(data)} bytes.*need 72'):
        contacts_from_point_cloud2(make_cloud(flavour, POINTS, NORMALS, data=data))


@FLAVOURS
def test_point_cloud2_wrong_count(flavour):
    pts = np.vstack([POINTS, POINTS[:1] + 1])
    nrm = np.vstack([NORMALS, NORMALS[:1]])
    with pytest.raises(MessageError, match='expected 3 contacts, got 4'):
        contacts_from_point_cloud2(make_cloud(flavour, pts, nrm))


@FLAVOURS
def test_point_cloud2_bad_tables(flavour):
    fields, _ = point_cloud2_fields('packed')
    as_int = [(n, o, 5 if n == 'z' else d) for n, o, d in fields]
    with pytest.raises(MessageError, match="field 'z' has datatype INT32"):
        contacts_from_point_cloud2(make_cloud(flavour, POINTS, NORMALS, fields=as_int))
    beyond = [(n, 40 if n == 'normal_z' else o, d) for n, o, d in fields]
    with pytest.raises(MessageError, match="'normal_z' at offset 40 does not fit"):
        contacts_from_point_cloud2(make_cloud(flavour, POINTS, NORMALS, fields=beyond))
    twice = fields + [('x', 0, 7)]
    with pytest.raises(MessageError, match="'x' appears twice"):
        contacts_from_point_cloud2(make_cloud(flavour, POINTS, NORMALS, fields=twice))
    msg = make_cloud(flavour, POINTS, NORMALS)
    msg.point_step = 0
    with pytest.raises(MessageError, match='point_step is 0'):
        contacts_from_point_cloud2(msg)
    msg = make_cloud(flavour, POINTS, NORMALS, width=1, height=3, row_step=4)
    with pytest.raises(MessageError, match='row_step 4 <'):
        contacts_from_point_cloud2(msg)


@FLAVOURS
def test_point_cloud2_nan(flavour):
    nrm = NORMALS.copy()
    nrm[2, 1] = math.nan
    with pytest.raises(MessageError, match='normal of contact 3 is not finite'):
        contacts_from_point_cloud2(make_cloud(flavour, POINTS, nrm))


# -- wrench ------------------------------------------------------------------------------

@FLAVOURS
def test_wrench(flavour):
    w = wrench_from_msg(make_wrench(flavour, [1, 2, 3, 4, 5, 6], 2_000_000_005, 'tool0'))
    np.testing.assert_array_equal(w.wrench, [1, 2, 3, 4, 5, 6])
    assert (w.frame_id, w.stamp_ns) == ('tool0', 2_000_000_005)
    with pytest.raises(MessageError, match='not finite'):
        wrench_from_msg(make_wrench(flavour, [0, 0, math.inf, 0, 0, 0]))
    # finite but beyond what the solver takes (it squares loads): refused here, so that the
    # node counts it invalid and keeps its last good wrench (it had counted solver errors)
    w = wrench_from_msg(make_wrench(flavour, [1e100, 0, 0, 0, 0, -1e100]))
    assert w.wrench.tolist() == [1e100, 0, 0, 0, 0, -1e100]
    with pytest.raises(MessageError, match=r'component beyond 1e\+100'):
        wrench_from_msg(make_wrench(flavour, [0, 0, -1e200, 0, 0, 0]))


# -- builders ------------------------------------------------------------------------------

def test_builders_rclpy_and_rosbags_agree():
    """Both bundles build the same messages; rosbags bytes decode in rclpy."""
    wrench = np.array([0.5, -1.0, 3.25, 0.125, 0.0, -2.0])
    forces = [6.5, 7.0, 8.25]
    labels = ('j1', 'j2', 'j3')
    built = {}
    for name, types in (('rclpy', MessageTypes.from_rclpy()),
                        ('rosbags', MessageTypes.from_typestore(TS))):
        header = build_header(types, 3_000_000_007, 'object')
        built[name] = (build_wrench_stamped(types, header, wrench),
                       build_normal_forces(types, normal_forces_layout(types, labels), forces))
    rb_ws, rb_fa = built['rosbags']
    ws = deserialize_message(
        bytes(TS.serialize_cdr(rb_ws, 'geometry_msgs/msg/WrenchStamped')), WrenchStamped)
    fa = deserialize_message(
        bytes(TS.serialize_cdr(rb_fa, 'std_msgs/msg/Float64MultiArray')), Float64MultiArray)
    ws_r, fa_r = built['rclpy']
    assert ws == ws_r
    assert fa == fa_r
    assert ws.header.stamp.sec == 3 and ws.header.stamp.nanosec == 7
    assert list(fa.data) == forces
    assert [(d.label, d.size, d.stride) for d in fa.layout.dim] == [('j1,j2,j3', 3, 3)]
    f, m = ws.wrench.force, ws.wrench.torque
    assert [f.x, f.y, f.z, m.x, m.y, m.z] == wrench.tolist()
    assert deserialize_message(serialize_message(fa_r), Float64MultiArray) == fa_r


# -- markers geometry ------------------------------------------------------------------------

@pytest.mark.parametrize('mu', [0.3, 1.0])
def test_friction_cone_triangles(mu):
    p = np.array([0.1, 0.2, 0.3])
    n = np.array([0.0, 0.0, 1.0])
    t1, t2 = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    tri = friction_cone_triangles(p, n, t1, t2, mu, 0.5, facets=8).reshape(8, 3, 3)
    np.testing.assert_allclose(tri[:, 0], np.broadcast_to(p, (8, 3)))
    rim = tri[:, 1:].reshape(-1, 3) - p
    np.testing.assert_allclose(rim @ n, 0.5)                                   # height
    np.testing.assert_allclose(np.linalg.norm(rim[:, :2], axis=1) / (rim @ n), mu)  # angle
    np.testing.assert_allclose(tri[1:, 1], tri[:-1, 2])                       # closed fan


def test_slip_colour():
    assert slip_colour(-0.1)[:3] == (1.0, 0.0, 0.0)
    assert slip_colour(0.5)[:3] == (0.0, 1.0, 0.0)
    assert slip_colour(2.0) == slip_colour(0.5)
    r, g, _, _ = slip_colour(0.25)
    assert 0 < r < 1 and 0.5 < g < 1
    assert slip_colour(math.nan)[:3] == (0.5, 0.5, 0.5)
