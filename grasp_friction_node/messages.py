"""
ROS message <-> numpy conversion, duck-typed and free of ROS imports.

Every reader here works on rclpy messages and on rosbags dataclass messages
alike, because both expose the same field names: rclpy stores ``uint8[]`` as
``array('B')`` or ``bytes`` and ``float64[]`` as ``array('d')``, rosbags stores
both as numpy arrays; both give ``header.stamp.sec`` / ``.nanosec``. No ROS
module is imported, so the package root may import this module.

Readers (input side) raise :class:`MessageError` with a message that names
the field and what was wrong. Builders (output side) take the message classes
as a :class:`MessageTypes` bundle, so the node passes rclpy classes and the
bag replay passes rosbags classes, and both build the same messages.

Conventions are those of ``screws.py``: a wrench is ``(f; m)`` with ``m`` the
moment about the origin of the frame the contacts are given in; normals point
into the object; SI units (m, N, N m, s).
"""

from dataclasses import dataclass
import math
import struct
from types import SimpleNamespace

import numpy as np

from .grip import LOAD_MAX

#: PointCloud2 fields a contacts cloud must carry (sensor_msgs/PointField names).
CLOUD_FIELDS = ('x', 'y', 'z', 'normal_x', 'normal_y', 'normal_z')

#: sensor_msgs/PointField datatype codes this reader accepts, as numpy kinds.
_POINTFIELD_FLOATS = {7: 'f4', 8: 'f8'}  # FLOAT32, FLOAT64

#: sensor_msgs/PointField datatype names, for error messages.
_POINTFIELD_NAMES = {1: 'INT8', 2: 'UINT8', 3: 'INT16', 4: 'UINT16', 5: 'INT32',
                     6: 'UINT32', 7: 'FLOAT32', 8: 'FLOAT64'}

#: Number of contacts (fingers) a grasp has.
FINGERS = 3


class MessageError(ValueError):
    """
    A message cannot be converted: wrong count, non-finite value, bad layout.

    The message names the offending field and what was wrong with it.
    """


@dataclass(frozen=True, eq=False)
class Contacts:
    """
    Contacts read from one message.

    Attributes
    ----------
    points : ndarray, shape (n, 3)
        Contact points [m], row ``i`` is finger ``i``.
    normals : ndarray, shape (n, 3)
        Normals as given by the message (any non-zero length; the sign is
        whatever the sender used, see ``normals_point_into_object``).
    frame_id : str
        ``header.frame_id`` of the message.
    stamp_ns : int
        ``header.stamp`` in nanoseconds.

    """

    points: np.ndarray
    normals: np.ndarray
    frame_id: str
    stamp_ns: int


@dataclass(frozen=True, eq=False)
class Wrench:
    """
    External wrench read from one ``geometry_msgs/WrenchStamped``.

    Attributes
    ----------
    wrench : ndarray, shape (6,)
        ``(f; m)`` [N; N m], moment about the origin of ``frame_id``.
    frame_id : str
        ``header.frame_id`` of the message.
    stamp_ns : int
        ``header.stamp`` in nanoseconds.

    """

    wrench: np.ndarray
    frame_id: str
    stamp_ns: int


def stamp_to_ns(stamp):
    """
    Return a ``builtin_interfaces/Time`` (``sec``, ``nanosec``) as integer ns.

    Raises
    ------
    MessageError
        If ``nanosec`` is not below 1e9 (such a stamp has no unique meaning).

    """
    nanosec = int(stamp.nanosec)
    if not 0 <= nanosec < 1_000_000_000:
        raise MessageError(f'header.stamp.nanosec is {nanosec}, must be below 1e9')
    return int(stamp.sec) * 1_000_000_000 + nanosec


def ns_to_sec_nanosec(stamp_ns):
    """Split integer nanoseconds into ``(sec, nanosec)`` with ``0 <= nanosec < 1e9``."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return sec, nanosec


def quaternion_z_axis(x, y, z, w):
    """
    Return the z axis of the rotation given by quaternion ``(x, y, z, w)``.

    The quaternion is normalised first, so any length from 1e-6 up is accepted.
    That axis is the third column of the rotation matrix:
    ``(2(xz + wy), 2(yz - wx), 1 - 2(x^2 + y^2))``.

    Raises
    ------
    MessageError
        If the quaternion is not finite or has zero length.

    """
    if not all(map(math.isfinite, (x, y, z, w))):
        raise MessageError(f'orientation ({x}, {y}, {z}, {w}) is not finite')
    big = max(abs(x), abs(y), abs(z), abs(w))
    if big < 1e-6:  # also what a default-constructed (all-zero) orientation gives
        raise MessageError(f'orientation ({x}, {y}, {z}, {w}) has zero length')
    x, y, z, w = x / big, y / big, z / big, w / big   # no overflow in the squares
    s = 2.0 / (x * x + y * y + z * z + w * w)
    return (s * (x * z + w * y), s * (y * z - w * x), 1.0 - s * (x * x + y * y))


def _check_count(n, expected, what):
    if expected is not None and n != expected:
        raise MessageError(f'{what}: expected {expected} contacts, got {n}')


def _check_finite(points, normals, what):
    for name, arr in (('position', points), ('normal', normals)):
        bad = ~np.isfinite(arr).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise MessageError(f'{what}: {name} of contact {i + 1} is not finite: '
                               f'{arr[i].tolist()}')


def contacts_from_pose_array(msg, expected=FINGERS):
    """
    Read contacts from a ``geometry_msgs/PoseArray``.

    Pose ``i`` is finger ``i``: its position is the contact point and the z
    axis of its orientation is the normal.

    Parameters
    ----------
    msg : geometry_msgs/PoseArray
        The message, rclpy or rosbags.
    expected : int or None
        Required number of poses (``None``: any).

    Returns
    -------
    Contacts

    Raises
    ------
    MessageError
        Wrong number of poses, non-finite value, zero-length quaternion.

    """
    poses = msg.poses
    _check_count(len(poses), expected, 'PoseArray')
    points = np.empty((len(poses), 3))
    normals = np.empty((len(poses), 3))
    for i, pose in enumerate(poses):
        p, q = pose.position, pose.orientation
        points[i] = (p.x, p.y, p.z)
        try:
            normals[i] = quaternion_z_axis(q.x, q.y, q.z, q.w)
        except MessageError as exc:
            raise MessageError(f'PoseArray: pose {i + 1}: {exc}') from None
    _check_finite(points, normals, 'PoseArray')
    return Contacts(points, normals, msg.header.frame_id, stamp_to_ns(msg.header.stamp))


def _as_bytes(data):
    """Return ``data`` (bytes, array('B'), list, numpy uint8) as a bytes-like buffer."""
    if isinstance(data, (bytes, bytearray)):
        return data
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data, dtype=np.uint8)
    return bytes(data)


def cloud_dtype(fields, point_step, is_bigendian, names=CLOUD_FIELDS):
    """
    Return the numpy structured dtype reading ``names`` from a PointCloud2.

    Parameters
    ----------
    fields : sequence of sensor_msgs/PointField
        ``name``, ``offset``, ``datatype``, ``count`` of each field.
    point_step : int
        Bytes per point; the dtype's itemsize.
    is_bigendian : bool
        Byte order of the data.
    names : sequence of str
        Fields to read; each must be present, FLOAT32 or FLOAT64, and fit
        inside ``point_step``.

    Raises
    ------
    MessageError
        A field is missing, duplicated, of another datatype, or out of bounds.

    """
    order = '>' if is_bigendian else '<'
    by_name = {}
    for f in fields:
        if f.name in by_name:
            raise MessageError(f'PointCloud2: field {f.name!r} appears twice')
        by_name[f.name] = f
    formats, offsets = [], []
    for name in names:
        f = by_name.get(name)
        if f is None:
            raise MessageError(f'PointCloud2: missing field {name!r} (has {sorted(by_name)})')
        kind = _POINTFIELD_FLOATS.get(int(f.datatype))
        if kind is None:
            raise MessageError(
                f'PointCloud2: field {name!r} has datatype '
                f'{_POINTFIELD_NAMES.get(int(f.datatype), int(f.datatype))}, '
                'expected FLOAT32 or FLOAT64')
        if int(f.count) < 1:
            raise MessageError(f'PointCloud2: field {name!r} has count {f.count}')
        end = int(f.offset) + int(kind[1])
        if int(f.offset) < 0 or end > point_step:
            raise MessageError(f'PointCloud2: field {name!r} at offset {f.offset} does not '
                               f'fit in point_step {point_step}')
        formats.append(order + kind)
        offsets.append(int(f.offset))
    return np.dtype({'names': list(names), 'formats': formats, 'offsets': offsets,
                     'itemsize': point_step})


def contacts_from_point_cloud2(msg, expected=FINGERS):
    """
    Read contacts from a ``sensor_msgs/PointCloud2``.

    Fields ``x y z normal_x normal_y normal_z`` (FLOAT32 or FLOAT64) are read
    by name and offset with stride ``point_step``; rows of an organised cloud
    (``height > 1``) start every ``row_step`` bytes. This covers packed
    layouts (offsets 0..20, step 24/28) and PCL's aligned ``PointNormal``
    (offsets 0/4/8/16/20/24, step 48), little- and big-endian. Point ``i`` in
    row-major order is finger ``i``.

    Parameters
    ----------
    msg : sensor_msgs/PointCloud2
        The message, rclpy or rosbags.
    expected : int or None
        Required number of points (``None``: any).

    Returns
    -------
    Contacts

    Raises
    ------
    MessageError
        Missing field, wrong datatype, bad steps, data too short, wrong count,
        non-finite value.

    """
    width, height = int(msg.width), int(msg.height)
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    n = width * height
    _check_count(n, expected, 'PointCloud2')
    if point_step <= 0:
        raise MessageError(f'PointCloud2: point_step is {point_step}')
    dtype = cloud_dtype(msg.fields, point_step, bool(msg.is_bigendian))
    if height > 1 and row_step < width * point_step:
        raise MessageError(f'PointCloud2: row_step {row_step} < width {width} x '
                           f'point_step {point_step}')
    stride = row_step if height > 1 else width * point_step
    buf = _as_bytes(msg.data)
    need = 0 if n == 0 else (height - 1) * stride + width * point_step
    if len(buf) < need:
        raise MessageError(f'PointCloud2: data has {len(buf)} bytes, {width}x{height} points '
                           f'need {need}')
    cloud = np.ndarray((height, width), dtype=dtype, buffer=buf, strides=(stride, point_step))
    cloud = cloud.reshape(-1)
    points = np.stack([cloud['x'], cloud['y'], cloud['z']], axis=-1).astype(float)
    normals = np.stack([cloud['normal_x'], cloud['normal_y'], cloud['normal_z']],
                       axis=-1).astype(float)
    _check_finite(points, normals, 'PointCloud2')
    return Contacts(points, normals, msg.header.frame_id, stamp_to_ns(msg.header.stamp))


def point_cloud2_fields(layout='packed', dtype='<f4'):
    """
    Return ``[(name, offset, datatype)]`` and ``point_step`` of a contacts cloud.

    ``layout`` is ``'packed'`` (six consecutive values) or ``'pcl'`` (PCL's
    aligned ``PointNormal``: offsets 0/4/8/16/20/24, curvature at 32, step
    48; FLOAT32 only). Used by :func:`point_cloud2_data` and by tests and
    tools that write clouds.
    """
    itemsize = np.dtype(dtype).itemsize
    datatype = 7 if itemsize == 4 else 8
    if layout == 'packed':
        fields = [(name, i * itemsize, datatype) for i, name in enumerate(CLOUD_FIELDS)]
        return fields, 6 * itemsize
    if layout == 'pcl':
        if itemsize != 4:
            raise ValueError('the PCL layout is FLOAT32 only')
        offsets = (0, 4, 8, 16, 20, 24, 32)
        names = CLOUD_FIELDS + ('curvature',)
        return [(name, off, 7) for name, off in zip(names, offsets)], 48
    raise ValueError(f"layout must be 'packed' or 'pcl', got {layout!r}")


def point_cloud2_data(points, normals, layout='packed', dtype='<f4'):
    """
    Return the ``data`` bytes of a contacts cloud for ``points`` and ``normals``.

    The field table and step are those of :func:`point_cloud2_fields`; the
    byte order follows ``dtype`` (``'<f4'``, ``'>f4'``, ``'<f8'``, ...).
    Unused bytes (padding, curvature) are zero.
    """
    fields, step = point_cloud2_fields(layout, dtype)
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    normals = np.asarray(normals, dtype=float).reshape(-1, 3)
    rec = np.zeros(len(points), np.dtype({
        'names': [f[0] for f in fields[:6]], 'formats': [dtype] * 6,
        'offsets': [f[1] for f in fields[:6]], 'itemsize': step}))
    for k, name in enumerate(CLOUD_FIELDS):
        rec[name] = points[:, k] if k < 3 else normals[:, k - 3]
    return rec.tobytes()


def wrench_from_msg(msg):
    """
    Read a ``geometry_msgs/WrenchStamped`` into a :class:`Wrench`.

    Raises
    ------
    MessageError
        If a component is not finite, or beyond ``LOAD_MAX`` in magnitude.

    """
    f, m = msg.wrench.force, msg.wrench.torque
    values = (f.x, f.y, f.z, m.x, m.y, m.z)
    # map, not a generator: this runs for every wrench, at up to 1 kHz in the node
    if not all(map(math.isfinite, values)):
        raise MessageError(f'WrenchStamped: wrench {list(values)} is not finite')
    if max(map(abs, values)) > LOAD_MAX:       # (the solver's limit: it squares loads)
        raise MessageError(f'WrenchStamped: wrench {list(values)} has a component beyond '
                           f'{LOAD_MAX:g} (N, N·m)')
    return Wrench(np.array(values, dtype=float), msg.header.frame_id,
                  stamp_to_ns(msg.header.stamp))


#: CDR encapsulation ids (the first two bytes of a serialized message) -> byte order.
_CDR_BYTE_ORDER = {b'\x00\x00': '>', b'\x00\x01': '<'}   # CDR_BE, CDR_LE (XCDR1)
_STAMP_AND_LENGTH = {order: struct.Struct(order + 'iII') for order in '<>'}
_SIX_DOUBLES = {order: struct.Struct(order + '6d') for order in '<>'}


def wrench_stamped_from_cdr(data):
    """
    Read a serialized ``geometry_msgs/WrenchStamped`` into a duck-typed message.

    A subscription with ``raw=True`` hands over the CDR bytes; reading the
    few fields here costs about a microsecond, where rclpy's deserialisation
    into message objects costs tens. The result has the fields
    :func:`wrench_from_msg` reads (``header.stamp.sec`` / ``.nanosec``,
    ``header.frame_id``, ``wrench.force.x`` ... ``wrench.torque.z``).

    Only classic CDR (XCDR1, either byte order) is read, which is what the
    ROS 2 middlewares send for this type; the caller falls back to the
    middleware's own deserialiser when this raises.

    Raises
    ------
    MessageError
        Another encapsulation, data too short, a bad string.

    """
    data = bytes(data)
    order = _CDR_BYTE_ORDER.get(data[:2])
    if order is None:
        raise MessageError(f'WrenchStamped: CDR encapsulation {data[:2].hex()} not read here')
    try:
        sec, nanosec, length = _STAMP_AND_LENGTH[order].unpack_from(data, 4)
        end = 16 + length   # the string's bytes, its NUL terminator included
        if length < 1 or data[end - 1] != 0:
            raise MessageError('WrenchStamped: frame_id is not a NUL-terminated CDR string')
        frame_id = data[16:end - 1].decode('utf-8')
        # doubles align to 8 bytes, counted from the end of the 4-byte encapsulation
        values = _SIX_DOUBLES[order].unpack_from(data, end + (4 - end) % 8)
    except (struct.error, IndexError, UnicodeDecodeError) as exc:
        raise MessageError(f'WrenchStamped: unreadable CDR: {exc}') from None
    ns = SimpleNamespace
    return ns(header=ns(stamp=ns(sec=sec, nanosec=nanosec), frame_id=frame_id),
              wrench=ns(force=ns(x=values[0], y=values[1], z=values[2]),
                        torque=ns(x=values[3], y=values[4], z=values[5])))


def float64_multi_array_cdr_prefix(layout, count):
    """
    Return the little-endian CDR of a ``std_msgs/Float64MultiArray`` up to its doubles.

    ``layout`` is a ``MultiArrayLayout`` (rclpy or rosbags), ``count`` the
    length of ``data``. Appending ``count`` little-endian doubles
    (``numpy.float64.tobytes()``) gives the whole serialized message, so a
    node can publish a fixed layout with new values for the cost of a
    concatenation. Padding bytes are zero.
    """
    out = bytearray(b'\x00\x01\x00\x00')   # CDR_LE; alignment counts from after this

    def align(n):
        out.extend(bytes(-(len(out) - 4) % n))

    out += struct.pack('<I', len(layout.dim))
    for d in layout.dim:
        label = d.label.encode('utf-8') + b'\x00'
        out += struct.pack('<I', len(label)) + label
        align(4)
        out += struct.pack('<II', d.size, d.stride)
    out += struct.pack('<II', layout.data_offset, count)
    align(8)
    return bytes(out)


@dataclass(frozen=True)
class MessageTypes:
    """
    The message classes the builders instantiate.

    Fill it from rclpy with :meth:`from_rclpy` or from a rosbags typestore
    with :meth:`from_typestore`; the builders only call the classes with
    keyword arguments for every field, which both kinds accept.
    """

    Time: type
    Header: type
    Vector3: type
    Wrench: type
    WrenchStamped: type
    MultiArrayDimension: type
    MultiArrayLayout: type
    Float64MultiArray: type
    #: True for rosbags classes, whose array fields must be numpy arrays.
    numpy_arrays: bool = False

    @classmethod
    def from_rclpy(cls):
        """Return the rclpy message classes (imports the ROS packages now)."""
        from builtin_interfaces.msg import Time
        from geometry_msgs.msg import Vector3
        from geometry_msgs.msg import Wrench as WrenchMsg
        from geometry_msgs.msg import WrenchStamped
        from std_msgs.msg import Float64MultiArray, Header
        from std_msgs.msg import MultiArrayDimension, MultiArrayLayout
        return cls(Time, Header, Vector3, WrenchMsg, WrenchStamped, MultiArrayDimension,
                   MultiArrayLayout, Float64MultiArray, numpy_arrays=False)

    @classmethod
    def from_typestore(cls, typestore):
        """Return the classes of a rosbags typestore (``get_typestore(...)``)."""
        t = typestore.types
        return cls(t['builtin_interfaces/msg/Time'], t['std_msgs/msg/Header'],
                   t['geometry_msgs/msg/Vector3'], t['geometry_msgs/msg/Wrench'],
                   t['geometry_msgs/msg/WrenchStamped'], t['std_msgs/msg/MultiArrayDimension'],
                   t['std_msgs/msg/MultiArrayLayout'], t['std_msgs/msg/Float64MultiArray'],
                   numpy_arrays=True)


def build_header(types, stamp_ns, frame_id):
    """Return a ``std_msgs/Header`` with the given stamp [ns] and frame."""
    sec, nanosec = ns_to_sec_nanosec(stamp_ns)
    return types.Header(stamp=types.Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def build_wrench_stamped(types, header, wrench):
    """Return a ``geometry_msgs/WrenchStamped`` with ``wrench = (f; m)``, shape (6,)."""
    w = [float(v) for v in wrench]
    return types.WrenchStamped(header=header, wrench=types.Wrench(
        force=types.Vector3(x=w[0], y=w[1], z=w[2]),
        torque=types.Vector3(x=w[3], y=w[4], z=w[5])))


def normal_forces_layout(types, labels):
    """
    Return the ``MultiArrayLayout`` of the normal-force command.

    One dimension, ``size = stride = len(labels)``, labelled with the joint
    (or finger) names joined by commas, in contact order.
    """
    n = len(labels)
    return types.MultiArrayLayout(
        dim=[types.MultiArrayDimension(label=','.join(labels), size=n, stride=n)],
        data_offset=0)


def build_normal_forces(types, layout, normal_forces):
    """Return a ``std_msgs/Float64MultiArray`` ``data = [N_1, N_2, N_3]`` [N]."""
    values = [float(v) for v in normal_forces]
    data = np.array(values, dtype=np.float64) if types.numpy_arrays else values
    return types.Float64MultiArray(layout=layout, data=data)


def friction_cone_triangles(point, normal, t1, t2, mu, height, facets=12):
    """
    Return the triangles of a polyhedral friction cone, shape ``(3 * facets, 3)``.

    Apex at ``point``, axis ``normal`` (unit, into the object), half-angle
    ``atan(mu)``: the rim is ``point + height (normal + mu (cos a t1 + sin a
    t2))``. Three rows per facet, the layout of an RViz ``TRIANGLE_LIST``.
    A zero ``height`` gives a degenerate (invisible) cone.
    """
    a = np.linspace(0.0, 2.0 * np.pi, facets + 1)
    rim = point + height * (normal + mu * (np.cos(a)[:, None] * t1 + np.sin(a)[:, None] * t2))
    tri = np.empty((facets, 3, 3))
    tri[:, 0] = point
    tri[:, 1] = rim[:-1]
    tri[:, 2] = rim[1:]
    return tri.reshape(-1, 3)


def slip_colour(slip_margin):
    """
    Return an RGBA tuple for a slip margin: green safe, yellow tight, red slipping.

    ``slip_margin`` is the library's ``1 - |F_i| / (mu_i N_i)`` style margin:
    ``>= 0.5`` green, ``0`` yellow-to-red, ``< 0`` (outside the cone) red.
    Non-finite margins are grey.
    """
    if not math.isfinite(slip_margin):
        return (0.5, 0.5, 0.5, 0.8)
    s = min(max(slip_margin / 0.5, 0.0), 1.0)  # 0 at the cone's surface, 1 when safe
    if slip_margin < 0.0:
        return (1.0, 0.0, 0.0, 0.8)
    return (1.0 - s, 0.5 + 0.5 * s, 0.0, 0.8)
