"""
A generated recording of a three-finger grasp: an object lifted, shaken and tilted.

The grasp is fixed: three fingertips on a tapered object (a cup narrowing
downwards, radius 35 mm at the grasp), a thumb on one side and two fingers
opposite it, slightly above and below the thumb. The surface leans 20 degrees,
so the inward normals point 20 degrees upwards and the squeeze helps carry the
weight. The external wrench on the object (everything but the fingers) is
expressed in the object frame ``object`` whose origin is on the cup's axis
between the fingertips:

- gravity ``m g`` rotated into the tilting object frame, and
- the inertial (d'Alembert) force ``-m a`` of the commanded motion,

both acting at the centre of mass ``c``, so the moment about the frame origin is
``c x f``. The motion has five phases: hold, lift (a smooth up-and-stop
acceleration), shake (a 3 Hz side-to-side oscillation under a Hann envelope),
tilt (about the object's y axis, the top towards the two fingers, to 50 degrees
and back, as when pouring) and hold. A small seeded Gaussian noise stands for
the force/torque sensor.

With the node's default parameters (mu 0.5, at most 100 N per finger) the grasp
needs mu 0.19 held upright. The strongest swings of the shake, and tipping
towards the fingers beyond about 43 degrees (about 0.65 s around the deepest
tilt), need more than mu 0.5: there no grip holds, the solver reports the pair
infeasible and the node publishes its best effort.

The arrays come from :func:`generate`; :func:`write_bag` writes them as a
rosbag2 bag (sqlite3 or mcap) on the node's input topics. This module imports
numpy only; rosbags is imported inside :func:`write_bag`.
"""

from dataclasses import dataclass

import numpy as np

#: Gravity in the world frame [m/s^2] (REP 103: z up).
GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class Scenario:
    """
    A generated recording, as arrays.

    Attributes
    ----------
    stamps_ns : ndarray of int64, shape (n,)
        Header stamp of wrench sample ``k`` [ns].
    contacts_stamps_ns : ndarray of int64, shape (m,)
        Header stamps of the contacts messages [ns] (a lower rate; a subset
        of ``stamps_ns``).
    points : ndarray, shape (3, 3)
        Fingertip contact points in the object frame [m] (fixed).
    normals : ndarray, shape (3, 3)
        Inward unit contact normals (fixed).
    wrenches : ndarray, shape (n, 6)
        External wrench ``(f; m)`` on the object [N, N m], moment about the
        object frame origin.
    tilt : ndarray, shape (n,)
        Tilt angle of the object about its y axis, towards the fingers [rad].
    phases : tuple of (str, float, float)
        ``(name, start_s, stop_s)`` of each phase of the motion.
    frame_id : str
        Frame of the contacts and of the wrench.
    mass : float
        Object mass [kg].
    com : ndarray, shape (3,)
        Centre of mass in the object frame [m].

    """

    stamps_ns: np.ndarray
    contacts_stamps_ns: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    wrenches: np.ndarray
    tilt: np.ndarray
    phases: tuple
    frame_id: str
    mass: float
    com: np.ndarray

    @property
    def times(self):
        """Time since the first sample [s], shape (n,)."""
        return (self.stamps_ns - self.stamps_ns[0]) * 1e-9


def grasp_geometry(radius=0.035, lean_deg=20.0):
    """
    Return ``(points, normals)`` of the scenario's three-finger grasp.

    The object's axis is its z axis. The thumb is at azimuth 0 and height 0;
    the two fingers at azimuths 180 -/+ 50 degrees, heights +/- 10 mm, all at
    ``radius`` from the axis. Normals point into the object, towards the axis
    and ``lean_deg`` upwards (a surface narrowing downwards); 0 gives a
    cylinder.
    """
    azimuth = np.deg2rad([0.0, 130.0, 230.0])
    height = np.array([0.0, 0.010, -0.010])
    radial = np.stack([np.cos(azimuth), np.sin(azimuth), np.zeros(3)], axis=1)
    points = radius * radial + height[:, None] * np.array([0.0, 0.0, 1.0])
    lean = np.deg2rad(lean_deg)
    normals = -np.cos(lean) * radial + np.sin(lean) * np.array([0.0, 0.0, 1.0])
    return points, normals


def _smooth_bump(t, start, stop):
    """Return ``sin(2 pi s)`` for ``s`` in [0, 1] over [start, stop], else 0 (zero mean)."""
    s = (t - start) / (stop - start)
    return np.where((s >= 0) & (s <= 1), np.sin(2 * np.pi * np.clip(s, 0, 1)), 0.0)


def _hann(t, start, stop):
    """Return a Hann window over [start, stop], 0 outside."""
    s = (t - start) / (stop - start)
    return np.where((s >= 0) & (s <= 1), 0.5 - 0.5 * np.cos(2 * np.pi * np.clip(s, 0, 1)), 0.0)


def generate(duration=8.0, rate=100.0, *, contacts_rate=25.0, mass=0.5, lift_accel=4.0,
             shake_accel=8.0, shake_hz=3.0, tilt_deg=50.0, noise=0.02, seed=7,
             start_ns=1_700_000_000 * 10**9):
    """
    Generate the lift / shake / tilt recording.

    Parameters
    ----------
    duration : float
        Length of the recording [s]; the phases scale with it.
    rate : float
        Sample rate of the external wrench (a force/torque sensor) [Hz].
    contacts_rate : float
        Rate of the contacts messages [Hz]; rounded so that ``rate`` is a
        multiple of it (the contacts are re-sent with every k-th wrench stamp).
    mass : float
        Object mass [kg].
    lift_accel : float
        Peak vertical acceleration of the lift [m/s^2].
    shake_accel : float
        Peak side-to-side (world y) acceleration of the shake [m/s^2].
    shake_hz : float
        Shake frequency [Hz].
    tilt_deg : float
        Largest tilt about the object's y axis, the top towards the fingers [deg].
    noise : float
        Standard deviation of the sensor noise on each force component [N]
        (moments get ``noise`` times 0.01 m).
    seed : int
        Seed of the noise generator; the same seed gives the same recording.
    start_ns : int
        Stamp of the first sample [ns].

    Returns
    -------
    Scenario

    """
    if duration <= 0 or rate <= 0 or contacts_rate <= 0:
        raise ValueError(f'duration and rates must be positive, got {duration}, {rate}, '
                         f'{contacts_rate}')
    n = max(int(round(duration * rate)), 1)
    period_ns = int(round(1e9 / rate))
    stamps_ns = start_ns + period_ns * np.arange(n, dtype=np.int64)
    t = (stamps_ns - start_ns) * 1e-9
    d = float(duration)
    phases = (('hold', 0.0, 0.08 * d), ('lift', 0.08 * d, 0.30 * d),
              ('shake', 0.30 * d, 0.58 * d), ('tilt', 0.58 * d, 0.90 * d),
              ('hold', 0.90 * d, d))
    _, lift0, lift1 = phases[1]
    _, shake0, shake1 = phases[2]
    _, tilt0, tilt1 = phases[3]

    accel = np.zeros((n, 3))      # world frame
    accel[:, 2] = lift_accel * _smooth_bump(t, lift0, lift1)
    accel[:, 1] = shake_accel * _hann(t, shake0, shake1) * np.sin(
        2 * np.pi * shake_hz * (t - shake0))
    tilt = np.deg2rad(tilt_deg) * _hann(t, tilt0, tilt1)

    # Object orientation R = Ry(-tilt) (the top goes to -x, towards the fingers):
    # world = R @ object, so object = R.T @ world.
    c, s = np.cos(-tilt), np.sin(-tilt)
    world = mass * (GRAVITY - accel)          # gravity plus d'Alembert force, world frame
    force = np.empty_like(world)
    force[:, 0] = c * world[:, 0] - s * world[:, 2]
    force[:, 1] = world[:, 1]
    force[:, 2] = s * world[:, 0] + c * world[:, 2]
    com = np.array([0.004, 0.0, -0.025])
    moment = np.cross(com, force)

    rng = np.random.default_rng(seed)
    wrenches = np.concatenate([force, moment], axis=1)
    wrenches += rng.normal(0.0, noise, (n, 6)) * np.array([1, 1, 1, 0.01, 0.01, 0.01])
    points, normals = grasp_geometry()
    every = max(int(round(rate / contacts_rate)), 1)
    return Scenario(stamps_ns=stamps_ns, contacts_stamps_ns=stamps_ns[::every], points=points,
                    normals=normals, wrenches=wrenches, tilt=tilt, phases=phases,
                    frame_id='object', mass=float(mass), com=com)


def quaternion_from_z_axis(normals):
    """
    Return unit quaternions ``(x, y, z, w)`` whose rotation takes z onto each normal.

    The shortest-arc rotation; for a normal along -z, a half turn about x.
    This is how a ``geometry_msgs/PoseArray`` carries contact normals (the
    node reads the z axis of each pose's orientation).

    Parameters
    ----------
    normals : array-like, shape (..., 3)
        Directions (any non-zero length).

    Returns
    -------
    ndarray, shape (..., 4)

    """
    n = np.asarray(normals, dtype=float)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    q = np.empty(n.shape[:-1] + (4,))
    q[..., 0] = -n[..., 1]          # z x n
    q[..., 1] = n[..., 0]
    q[..., 2] = 0.0
    q[..., 3] = 1.0 + n[..., 2]     # 1 + z . n
    flip = q[..., 3] < 1e-9         # n = -z: any axis in the xy-plane
    q[flip] = (1.0, 0.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


#: Default topic names: the node's inputs, resolved in the root namespace.
CONTACTS_TOPIC = '/contacts'
WRENCH_TOPIC = '/external_wrench'


def write_bag(scenario, path, *, storage='mcap', contacts_type='pose_array',
              contacts_topic=CONTACTS_TOPIC, wrench_topic=WRENCH_TOPIC,
              contacts_delay_ns=100_000, wrench_delay_ns=300_000):
    """
    Write a scenario as a rosbag2 bag on the node's input topics.

    Every wrench sample gives one ``geometry_msgs/WrenchStamped`` and every
    contacts stamp one contacts message (``geometry_msgs/PoseArray``, or
    ``sensor_msgs/PointCloud2`` in the packed x y z normal_x normal_y normal_z
    layout, FLOAT64 so that the points survive exactly), each with its header
    stamp. The bag's receive time of each message is its stamp plus a small
    transport delay: a sample's contacts just before its wrench.

    Parameters
    ----------
    scenario : Scenario
        What to write (from :func:`generate`).
    path : str or pathlib.Path
        Bag directory to create; it must not exist.
    storage : {'mcap', 'sqlite3'}
        rosbag2 storage plugin.
    contacts_type : {'pose_array', 'point_cloud2'}
        Message type of the contacts topic.
    contacts_topic, wrench_topic : str
        Topic names.
    contacts_delay_ns, wrench_delay_ns : int
        Receive time minus stamp of each topic [ns].

    Returns
    -------
    int
        Number of messages written.

    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores

    from grasp_friction_node import messages

    plugins = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
    if storage not in plugins:
        raise ValueError(f"storage must be 'mcap' or 'sqlite3', got {storage!r}")
    ts = get_typestore(Stores.ROS2_JAZZY)
    t = ts.types
    types = messages.MessageTypes.from_typestore(ts)
    if contacts_type == 'pose_array':
        contacts_msgtype = 'geometry_msgs/msg/PoseArray'
        quats = quaternion_from_z_axis(scenario.normals)
        poses = [t['geometry_msgs/msg/Pose'](
            position=t['geometry_msgs/msg/Point'](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=t['geometry_msgs/msg/Quaternion'](
                x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))
            for p, q in zip(scenario.points, quats)]

        def contacts_msg(header):
            return t[contacts_msgtype](header=header, poses=poses)
    elif contacts_type == 'point_cloud2':
        contacts_msgtype = 'sensor_msgs/msg/PointCloud2'
        fields, step = messages.point_cloud2_fields('packed', '<f8')
        point_field = t['sensor_msgs/msg/PointField']
        field_msgs = [point_field(name=name, offset=off, datatype=dt, count=1)
                      for name, off, dt in fields]
        data = np.frombuffer(messages.point_cloud2_data(
            scenario.points, scenario.normals, 'packed', '<f8'), np.uint8)

        def contacts_msg(header):
            return t[contacts_msgtype](
                header=header, height=1, width=len(scenario.points), fields=field_msgs,
                is_bigendian=False, point_step=step, row_step=step * len(scenario.points),
                data=data, is_dense=True)
    else:
        raise ValueError(
            f"contacts_type must be 'pose_array' or 'point_cloud2', got {contacts_type!r}")

    # Every message with its receive time (a sample's contacts just before its wrench).
    log = [(int(stamp) + wrench_delay_ns, 0, k) for k, stamp in enumerate(scenario.stamps_ns)]
    log += [(int(stamp) + contacts_delay_ns, 1, k)
            for k, stamp in enumerate(scenario.contacts_stamps_ns)]
    log.sort()
    with Writer(path, version=9, storage_plugin=plugins[storage]) as writer:
        wrench_conn = writer.add_connection(wrench_topic, 'geometry_msgs/msg/WrenchStamped',
                                            typestore=ts)
        contacts_conn = writer.add_connection(contacts_topic, contacts_msgtype, typestore=ts)
        for t_ns, is_contacts, k in log:
            if is_contacts:
                header = messages.build_header(types, scenario.contacts_stamps_ns[k],
                                               scenario.frame_id)
                writer.write(contacts_conn, t_ns,
                             ts.serialize_cdr(contacts_msg(header), contacts_msgtype))
            else:
                header = messages.build_header(types, scenario.stamps_ns[k], scenario.frame_id)
                writer.write(wrench_conn, t_ns, ts.serialize_cdr(
                    messages.build_wrench_stamped(types, header, scenario.wrenches[k]),
                    'geometry_msgs/msg/WrenchStamped'))
    return len(log)
