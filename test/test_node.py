"""
The node on real rclpy and Fast DDS: in-process, and as the installed executable.

Each test has its own rclpy Context on this module's ROS domain (localhost
discovery) and its own namespace, so runs in parallel on one machine do not see
each other. Every output is compared with a direct call of the library.
"""

import math
import os
from pathlib import Path
import shutil
import signal
import struct
import subprocess
import sys
import time
import uuid

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Pose, PoseArray, WrenchStamped
from grasp_friction_node import Grasp
from grasp_friction_node.messages import contacts_from_pose_array, MessageError
from grasp_friction_node.messages import point_cloud2_data, wrench_stamped_from_cdr
from grasp_friction_node.messages import point_cloud2_fields, slip_colour
from grasp_friction_node.node import _WithInfo, _wrench_from_raw, EXECUTORS, GraspFrictionNode
from grasp_friction_node.node import make_executor
from grasp_friction_node.node import parse_options, RCLError, spin
from grasp_friction_node.pipeline import Settings
from grasp_friction_node.scenario import quaternion_from_z_axis
import numpy as np
import pytest
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray
import yaml

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / 'config' / 'params.yaml'
#: This module's ROS domain (101..200, away from test.sh's 1..100).
DOMAIN = 101 + (os.getpid() * 7 + 1) % 100
TIMEOUT = 30.0   # generous: a loaded 2-core machine
R3 = math.sqrt(3) / 2
P2 = np.array([[1.0, 0, 0], [-0.5, R3, 0], [-0.5, -R3, 0]])   # the paper's Example 2
N2 = -P2
X2 = np.array([0, 0, -10.0, 0, 0, 0])
PG = np.array([[0.035, 0.0, 0.01], [-0.03, 0.018, -0.005], [-0.028, -0.02, 0.004]])
NG = np.array([[-1.0, 0.05, -0.1], [0.85, -0.5, 0.05], [0.8, 0.6, 0.0]])


def ros_env():
    """Return the environment for a child process on this module's domain."""
    return dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                PYTHONUNBUFFERED='1')


def stamp(msg, stamp_ns, frame):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg.header.frame_id = frame
    return msg


def pose_array(points, normals, stamp_ns=1_000_000_000, frame='object'):
    """Make an rclpy PoseArray whose orientations' z axes are ``normals``."""
    msg = PoseArray()
    for p, q in zip(points, quaternion_from_z_axis(np.asarray(normals, float))):
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = map(float, p)
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = \
            map(float, q)
        msg.poses.append(pose)
    return stamp(msg, stamp_ns, frame)


def point_cloud(points, normals, stamp_ns=1_000_000_000, frame='object', layout='pcl'):
    """Make an rclpy PointCloud2 of the contacts (PCL-aligned by default)."""
    fields, step = point_cloud2_fields(layout)
    msg = PointCloud2(height=1, width=len(points), is_bigendian=False, point_step=step,
                      row_step=step * len(points), is_dense=True,
                      data=point_cloud2_data(points, normals, layout),
                      fields=[PointField(name=n, offset=o, datatype=d, count=1)
                              for n, o, d in fields])
    return stamp(msg, stamp_ns, frame)


def wrench_msg(w, stamp_ns=1_000_000_000, frame='object'):
    """Make an rclpy WrenchStamped ``(f; m)``."""
    msg = WrenchStamped()
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = map(float, w)
    return stamp(msg, stamp_ns, frame)


def expected(points, normals, load, s=Settings(), via_pose_array=True):
    """
    Call the library directly with the settings' solver parameters.

    With ``via_pose_array`` the normals are first sent through a PoseArray's
    quaternions, as the node receives them (a last-bit difference in a normal
    moves the solver's answer by more than 1e-9).
    """
    if via_pose_array:
        c = contacts_from_pose_array(pose_array(points, normals))
        points, normals = c.points, c.normals
    return Grasp(points, normals).min_normal_forces(
        load, s.mu, safety_factor=s.safety_factor, min_force=s.min_normal_force,
        max_force=s.max_normal_force, objective=s.objective)


def wrench_array(msg):
    f, m = msg.wrench.force, msg.wrench.torque
    return np.array([f.x, f.y, f.z, m.x, m.y, m.z])


class Client:
    """Publishers of the node's inputs and recorders of all its outputs, in one namespace."""

    def __init__(self, context, namespace, contacts_type=PoseArray, qos=None,
                 executor='events'):
        qos = QoSProfile(depth=100) if qos is None else qos
        self.node = rclpy.create_node(f'client_{uuid.uuid4().hex[:8]}', namespace=namespace,
                                      context=context)
        self.pub_contacts = self.node.create_publisher(contacts_type, 'contacts', qos)
        self.pub_wrench = self.node.create_publisher(WrenchStamped, 'external_wrench', qos)
        self.forces, self.friction, self.markers, self.diagnostics = [], [[], [], []], [], []
        deep = QoSProfile(depth=1000)
        self.subs = [self.node.create_subscription(
            Float64MultiArray, 'normal_forces', self.forces.append, deep)]
        for i in range(3):
            self.subs.append(self.node.create_subscription(
                WrenchStamped, f'friction_wrench/finger_{i + 1}', self.friction[i].append, deep))
        self.subs.append(self.node.create_subscription(
            MarkerArray, 'markers', self.markers.append, deep))
        self.hardware_id = f'{namespace}/grasp_friction_node'
        self.subs.append(self.node.create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diag, deep))
        self.executor = make_executor(executor, context)
        self.executor.add_node(self.node)

    def _on_diag(self, msg):
        self.diagnostics += [s for s in msg.status if s.hardware_id == self.hardware_id]

    def spin_until(self, cond, timeout=TIMEOUT):
        """Spin until ``cond()`` is true; return whether it became true."""
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_for_graph(self):
        """Wait until every publisher and subscription is matched with the node."""
        ok = self.spin_until(lambda: self.pub_contacts.get_subscription_count() >= 1
                             and self.pub_wrench.get_subscription_count() >= 1
                             and all(s.get_publisher_count() >= 1 for s in self.subs))
        assert ok, 'the node under test was not discovered'
        self.spin_for(0.3)   # reliable endpoints: let the handshake finish

    def answer(self, contacts=None, wrench=None, timeout=TIMEOUT, resend=None):
        """
        Publish, wait for one more normal_forces and friction wrenches; return them.

        ``resend``: messages to publish again (with the same stamps) every 2 s until the
        answer comes: the first pair after discovery can be lost on a loaded machine (the
        reliable handshake not finished), and a node that never saw its contacts waits.
        """
        n, k = len(self.forces), [len(f) for f in self.friction]
        if contacts is not None:
            self.pub_contacts.publish(contacts)
        if wrench is not None:
            self.pub_wrench.publish(wrench)

        def got():
            return len(self.forces) > n and all(len(f) > j for f, j in zip(self.friction, k))
        end = time.monotonic() + timeout
        ok = False
        while not ok and time.monotonic() < end:
            ok = self.spin_until(got, min(2.0, max(0.0, end - time.monotonic()))
                                 if resend else timeout)
            if not ok and resend:
                for pub, msg in resend:
                    pub.publish(msg)
            if not resend:
                break
        assert ok, 'no answer'
        if resend:
            self.spin_for(0.5)     # the answers to a resend that crossed the first one
        return (np.array(self.forces[-1].data), np.stack(
            [wrench_array(f[-1]) for f in self.friction]), self.friction[0][-1].header)

    def last_status(self, cond=lambda s: True):
        """Wait for a diagnostics status satisfying ``cond``; return it."""
        start = len(self.diagnostics)
        ok = self.spin_until(lambda: any(cond(s) for s in self.diagnostics[start:]))
        assert ok, 'no such diagnostics status: ' + repr(
            [(s.level, s.message) for s in self.diagnostics[-3:]])
        return next(s for s in reversed(self.diagnostics) if cond(s))

    def destroy(self):
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def context():
    """Give a test its own initialised rclpy Context on this module's domain."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(params=EXECUTORS)
def executor(request):
    """Run a test under each executor the node offers."""
    return request.param


@pytest.fixture
def namespace():
    """Give a test a namespace of its own."""
    return f'/t{uuid.uuid4().hex[:10]}'


def start(context, namespace, msg_type=PoseArray, client_qos=None, executor='events',
          **params):
    """Create the node under test and a client in one executor; wait for discovery."""
    params.setdefault('diagnostics_rate', 20.0)
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = GraspFrictionNode(context=context, namespace=namespace,
                             parameter_overrides=overrides)
    client = Client(context, namespace, msg_type, client_qos, executor)
    client.executor.add_node(node)
    client.wait_for_graph()
    # the node publishes friction wrenches and markers only to matched subscribers
    outputs = [node._pub_forces, node._pub_markers] + node._pub_friction
    assert client.spin_until(lambda: all(p.get_subscription_count() for p in outputs))
    return node, client


def assert_answer(forces, friction, ref, tol=1e-9):
    scale = max(1.0, float(np.abs(ref.normal_forces).max()))
    np.testing.assert_allclose(forces, ref.normal_forces, atol=tol * scale)
    np.testing.assert_allclose(friction, ref.friction_wrenches, atol=tol * scale)
    assert np.isfinite(forces).all() and np.isfinite(friction).all()


def values(status):
    return {kv.key: kv.value for kv in status.values}


# -- in-process -----------------------------------------------------------------------------

def test_example2_every_output(context, namespace, executor):
    node, client = start(context, namespace, executor=executor,
                         joint_names=['thumb', 'index', 'middle'])
    try:
        client.pub_contacts.publish(pose_array(P2, N2, 5_000_000_000))
        forces, friction, header = client.answer(wrench=wrench_msg(X2, 5_002_000_000))
        ref = expected(P2, N2, X2)
        assert_answer(forces, friction, ref)
        np.testing.assert_allclose(forces, [10 / 3 / 0.5] * 3, rtol=1e-6)   # by hand
        assert (header.stamp.sec, header.stamp.nanosec) == (5, 2_000_000)
        assert header.frame_id == 'object'
        dim = client.forces[-1].layout.dim
        assert [(d.label, d.size, d.stride) for d in dim] == [('thumb,index,middle', 3, 3)]

        assert client.spin_until(lambda: client.markers)
        markers = client.markers[-1].markers
        assert markers[0].action == Marker.DELETEALL
        body = {(m.ns, m.id): m for m in markers[1:]}
        assert set(body) == {(ns, i) for ns in ('cone', 'normal', 'friction') for i in range(3)}
        scale = Settings().marker_force_scale
        for i in range(3):
            cone, normal, fric = body['cone', i], body['normal', i], body['friction', i]
            assert cone.type == Marker.TRIANGLE_LIST and len(cone.points) % 3 == 0
            assert cone.header.frame_id == 'object'
            apex = [(pt.x, pt.y, pt.z) for pt in cone.points[::3]]
            np.testing.assert_allclose(apex, np.broadcast_to(P2[i], (len(apex), 3)))
            tip = np.array([[q.x, q.y, q.z] for q in normal.points])
            np.testing.assert_allclose(tip[1], P2[i])
            np.testing.assert_allclose(tip[1] - tip[0], scale * forces[i] * N2[i], atol=1e-12)
            f = np.array([[q.x, q.y, q.z] for q in fric.points])
            np.testing.assert_allclose(f[1] - f[0], scale * friction[i, :3], atol=1e-12)
            rgba = slip_colour(float(ref.slip_margin[i]))
            assert (normal.color.r, normal.color.g, normal.color.b) == pytest.approx(rgba[:3])

        status = client.last_status(lambda s: values(s).get('answered') == '1')
        assert status.level == DiagnosticStatus.OK
        v = values(status)
        assert float(v['required_mu']) == pytest.approx(ref.required_mu, rel=1e-5)
        assert float(v['singularity_margin']) == pytest.approx(Grasp(P2, N2).margin, rel=1e-5)
        assert float(v['slip_margin_2']) == pytest.approx(ref.slip_margin[1], abs=1e-6)
        assert float(v['solve_time_ms']) > 0
        assert (v['invalid'], v['stale'], v['infeasible_solves'], v['node_errors']) == \
            ('0', '0', '0', '0')
        assert status.name == 'grasp_friction_node: grasp friction'
    finally:
        client.destroy()
        node.destroy_node()


def test_point_cloud_contacts_and_sensor_data_qos(context, namespace):
    node, client = start(context, namespace, PointCloud2, qos_profile_sensor_data,
                         contacts_type='point_cloud2', qos='sensor_data', publish_markers=False)
    try:
        load = np.array([0.3, -0.2, -4.0, 0.02, 0.01, -0.005])
        client.pub_contacts.publish(point_cloud(PG, NG))
        client.spin_until(lambda: node.pipeline.counters.received_contacts == 1)
        forces, friction, _ = client.answer(wrench=wrench_msg(load))
        assert_answer(forces, friction, expected(np.float32(PG), np.float32(NG), load,
                                                 via_pose_array=False))
        client.spin_for(0.3)
        assert client.markers == []
    finally:
        client.destroy()
        node.destroy_node()


def test_bad_input_is_counted_and_the_next_good_pair_answered(context, namespace, executor):
    node, client = start(context, namespace, executor=executor)
    c = node.pipeline.counters
    load = np.array([0.0, 0.3, -2.0, 0.0, 0.0, 0.01])
    try:
        client.pub_contacts.publish(pose_array(PG, NG))
        client.answer(wrench=wrench_msg(load))
        n_out = len(client.forces)
        singular = (np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, -1.0, 0]]),
                    np.array([[0, 1.0, 0], [1.0, 0, 0], [1.0, -1.0, 0]]))
        same = PG.copy()
        same[2] = same[1]
        nan = PG.copy()
        nan[0, 0] = math.nan
        bad = [('invalid', pose_array(PG[:2], NG[:2])),
               ('invalid', pose_array(nan, NG)),
               ('invalid', pose_array(same, NG)),
               ('singular', pose_array(*singular)),
               ('invalid', wrench_msg([math.inf, 0, 0, 0, 0, 0])),
               ('invalid', b'\x00\x01\x00\x00\x07')]   # a raw wrench, cut short
        for kind, msg in bad:
            before = getattr(c, kind)
            pub = client.pub_wrench if isinstance(msg, (WrenchStamped, bytes)) \
                else client.pub_contacts
            pub.publish(msg)
            assert client.spin_until(lambda: getattr(c, kind) == before + 1), kind
            status = client.last_status(lambda s: s.level == DiagnosticStatus.ERROR
                                        and values(s)[kind] == str(before + 1))
            assert kind in status.message
        client.pub_contacts.publish(pose_array(PG, NG))          # good again...
        client.spin_until(lambda: c.received_contacts == 6)
        client.pub_wrench.publish(wrench_msg(load, frame='tool0'))   # ...but wrong frame
        assert client.spin_until(lambda: c.frame_mismatch == 1)
        client.pub_wrench.publish(wrench_msg(load, stamp_ns=9_000_000_000))   # ...stale
        assert client.spin_until(lambda: c.stale == 1)
        status = client.last_status(lambda s: values(s)['stale'] == '1')
        assert status.level == DiagnosticStatus.WARN
        client.spin_for(0.2)
        assert len(client.forces) == n_out       # nothing answered the bad ones
        forces, friction, _ = client.answer(wrench=wrench_msg(load))
        assert_answer(forces, friction, expected(PG, NG, load))
        received = c.received_contacts + c.received_wrench
        assert received == 12 and received == (c.answered + c.waiting + c.invalid + c.stale
                                               + c.frame_mismatch + c.singular + c.infeasible
                                               + c.error)
        assert c.answered == len(client.forces) == 2 and node.node_errors == 0
    finally:
        client.destroy()
        node.destroy_node()


def test_parameter_changes_take_effect_on_the_next_solve(context, namespace, executor):
    node, client = start(context, namespace, executor=executor)
    load = np.array([0.0, 0.5, -3.0, 0.0, 0.0, 0.01])
    try:
        client.pub_contacts.publish(pose_array(PG, NG))
        forces, friction, _ = client.answer(wrench=wrench_msg(load))
        assert_answer(forces, friction, expected(PG, NG, load))
        ok = node.set_parameters([Parameter('friction_coefficient', value=[0.9, 0.8, 0.9]),
                                  Parameter('min_normal_force', value=1.0)])
        assert all(r.successful for r in ok)
        new = Settings(friction_coefficient=(0.9, 0.8, 0.9), min_normal_force=1.0,
                       diagnostics_rate=20.0)
        forces, friction, _ = client.answer(wrench=wrench_msg(load))
        assert_answer(forces, friction, expected(PG, NG, load, new))
        ok = node.set_parameters([Parameter('friction_coefficient', value=0.7)])  # scalar
        assert ok[0].successful
        forces, friction, _ = client.answer(wrench=wrench_msg(load))
        assert_answer(forces, friction, expected(PG, NG, load, new.with_changes(
            {'friction_coefficient': 0.7})))

        rejected = {
            'friction_coefficient': ([0.5, 0.5], '1 or 3 values'),
            'max_normal_force': (0.5, 'must exceed min_normal_force'),   # min is 1.0
            'objective': ('fastest', 'objective must be one of'),
            'safety_factor': (0.5, ''),          # out of the descriptor's range
            'contacts_type': ('point_cloud2', 'read-only'),
            'joint_names': (['a', 'a', 'b'], 'distinct'),
            'stamp_tolerance': ('long', ''),     # wrong type
        }
        for name, (value, reason) in rejected.items():
            r = node.set_parameters([Parameter(name, value=value)])[0]
            assert not r.successful, name
            assert reason in r.reason, (name, r.reason)
        assert node.pipeline.settings == new.with_changes({'friction_coefficient': 0.7})
        assert node.get_parameter('max_normal_force').value == 100.0
        forces2, _, _ = client.answer(wrench=wrench_msg(load))
        np.testing.assert_allclose(forces2, forces, rtol=1e-7)

        ok = node.set_parameters([Parameter('joint_names', value=['a', 'b', 'c']),
                                  Parameter('diagnostics_rate', value=50.0)])
        assert all(r.successful for r in ok)
        client.answer(wrench=wrench_msg(load))
        assert client.forces[-1].layout.dim[0].label == 'a,b,c'
        assert node._diag_timer.timer_period_ns == 20_000_000
        n = len(client.diagnostics)
        assert client.spin_until(lambda: len(client.diagnostics) > n)   # still reporting

        # through the parameter services, in this executor (clients created while spinning)
        params_client = AsyncParameterClient(client.node, f'{namespace}/grasp_friction_node')
        assert params_client.wait_for_services(timeout_sec=TIMEOUT)
        fut = params_client.set_parameters([Parameter('safety_factor', value=2.0),
                                            Parameter('max_normal_force', value=0.5)])
        assert client.spin_until(fut.done)
        ok, bad = fut.result().results
        assert ok.successful and not bad.successful and 'must exceed' in bad.reason
        assert node.pipeline.settings.safety_factor == 2.0
        forces, friction, _ = client.answer(wrench=wrench_msg(load))
        assert_answer(forces, friction, expected(PG, NG, load, new.with_changes(
            {'friction_coefficient': 0.7, 'safety_factor': 2.0})))
    finally:
        client.destroy()
        node.destroy_node()


def test_infeasible_none_is_counted_not_published(context, namespace):
    node, client = start(context, namespace, on_infeasible='none')
    try:
        client.pub_contacts.publish(pose_array(P2, N2))
        client.pub_wrench.publish(wrench_msg([0, 0, -500.0, 0, 0, 0]))
        assert client.spin_until(lambda: node.pipeline.counters.infeasible == 1)
        status = client.last_status(lambda s: values(s)['infeasible'] == '1')
        assert status.level == DiagnosticStatus.ERROR and 'infeasible' in status.message
        assert float(values(status)['required_mu']) > 0.5
        client.spin_for(0.2)
        assert client.forces == []
        forces, friction, _ = client.answer(wrench=wrench_msg(X2))
        assert_answer(forces, friction, expected(P2, N2, X2))
    finally:
        client.destroy()
        node.destroy_node()


def test_bad_startup_parameters_raise_with_a_reason(context):
    with pytest.raises(ValueError, match='max_normal_force .* must exceed'):
        GraspFrictionNode(context=context, parameter_overrides=[
            Parameter('min_normal_force', value=50.0), Parameter('max_normal_force', value=10.0)])


# -- the installed executable ------------------------------------------------------------------

NOT_SOURCES = {'.git', '.venv', 'build', 'install', 'log', '.hypothesis', '.pytest_cache', 'out'}


def venv_executable():
    """Return the console script installed in the venv (editable install)."""
    exe = Path(sys.executable).parent / 'grasp_friction_node'
    found = str(exe) if exe.exists() else shutil.which('grasp_friction_node')
    assert found, 'grasp_friction_node is not installed: run scripts/setup_venv.sh'
    return found


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    """Build a copy of the sources with colcon (about 3 s); return its install prefix."""
    ws = tmp_path_factory.mktemp('ws')

    def ignore(directory, names):
        top = Path(directory) == ROOT
        return [n for n in names if (top and n in NOT_SOURCES) or n == '__pycache__'
                or n.endswith('.egg-info')]

    shutil.copytree(ROOT, ws / 'src' / 'grasp_friction_node', ignore=ignore)
    proc = subprocess.run(
        [str(Path(sys.executable).parent / 'colcon'), '--log-base', str(ws / 'log'), 'build',
         '--base-paths', str(ws / 'src'), '--build-base', str(ws / 'build'),
         '--install-base', str(ws / 'install')],
        cwd=ws, env=dict(os.environ, COLCON_HOME=str(ws / 'colcon_home')),
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws / 'install' / 'grasp_friction_node'


def launch(kind, request):
    """
    Return ``(command, params file, environment, package dir)`` of an installed executable.

    ``venv``: the console script on the venv's PATH with ``config/params.yaml``
    (``venv-single``: the same, spinning the ``SingleThreadedExecutor``);
    ``colcon``: ``lib/grasp_friction_node/grasp_friction_node`` of a colcon
    install with the installed ``share/.../config/params.yaml``, importing the
    installed copy of the package (as ``. install/setup.bash`` arranges).
    """
    env = ros_env()
    if kind == 'venv':
        return [venv_executable()], PARAMS, env, ROOT / 'grasp_friction_node'
    if kind == 'venv-single':
        return [venv_executable(), '--executor', 'single'], PARAMS, env, \
            ROOT / 'grasp_friction_node'
    prefix = request.getfixturevalue('colcon_install')
    site = sorted((prefix / 'lib').glob('python3*/site-packages'))[0]
    env['PYTHONPATH'] = os.pathsep.join([str(site)] + [p for p in [
        os.environ.get('PYTHONPATH')] if p])
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(prefix)] + [p for p in [
        os.environ.get('AMENT_PREFIX_PATH')] if p])
    exe = prefix / 'lib' / 'grasp_friction_node' / 'grasp_friction_node'
    params = prefix / 'share' / 'grasp_friction_node' / 'config' / 'params.yaml'
    return [str(exe)], params, env, site / 'grasp_friction_node'


@pytest.fixture(params=['venv', 'venv-single', 'colcon'])
def node_process(request, tmp_path, namespace):
    """Start an installed executable with its params file in ``namespace``; stop it after."""
    exe, params, env, package = launch(request.param, request)
    log = open(tmp_path / 'node.log', 'w+')
    logger = f"{namespace.strip('/').replace('/', '.')}.grasp_friction_node"
    proc = subprocess.Popen(
        exe + ['--ros-args', '--params-file', str(params), '-r', f'__ns:={namespace}',
               '-p', 'diagnostics_rate:=20.0', '--log-level', f'{logger}:=debug'],
        env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    yield proc, log, package, request.param
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    log.seek(0)
    print(log.read())   # the node's own log: pytest shows it when the test failed
    log.close()


def test_installed_executable_with_params_file(context, namespace, node_process):
    proc, log, package, kind = node_process
    client = Client(context, namespace)
    params = yaml.safe_load(PARAMS.read_text())['grasp_friction_node']['ros__parameters']
    s = Settings.from_mapping(params)
    try:
        client.wait_for_graph()
        assert proc.poll() is None
        # Example 2, then a generic grasp under random loads
        contacts, wrench = pose_array(P2, N2, 7_000_000_000), wrench_msg(X2, 7_000_000_500)
        client.pub_contacts.publish(contacts)
        forces, friction, header = client.answer(
            wrench=wrench, resend=[(client.pub_contacts, contacts), (client.pub_wrench, wrench)])
        assert_answer(forces, friction, expected(P2, N2, X2, s))
        assert (header.stamp.sec, header.stamp.nanosec, header.frame_id) == (7, 500, 'object')
        assert [d.label for d in client.forces[-1].layout.dim] == [','.join(s.joint_names)]
        rng = np.random.default_rng(3)
        client.pub_contacts.publish(pose_array(PG, NG, 7_000_001_000))
        client.answer()   # contacts alone trigger a solve with the latest wrench
        for k in range(5):
            load = np.concatenate([rng.normal(0, 2, 3), rng.normal(0, 0.03, 3)])
            forces, friction, header = client.answer(
                wrench=wrench_msg(load, 7_000_002_000 + k))
            assert header.stamp.nanosec == 2_000 + k
            assert_answer(forces, friction, expected(PG, NG, load, s))

        # parameters through the parameter services, as `ros2 param set` would
        params_client = AsyncParameterClient(client.node, f'{namespace}/grasp_friction_node')
        assert params_client.wait_for_services(timeout_sec=TIMEOUT)

        def set_params(*ps):
            fut = params_client.set_parameters(list(ps))
            assert client.spin_until(fut.done)
            return fut.result().results

        r = set_params(Parameter('friction_coefficient', value=[0.9]))
        assert r[0].successful
        forces, friction, _ = client.answer(wrench=wrench_msg(load, 7_000_003_000))
        assert_answer(forces, friction, expected(PG, NG, load, s.with_changes(
            {'friction_coefficient': [0.9]})))
        r = set_params(Parameter('min_normal_force', value=200.0))
        assert not r[0].successful and 'must exceed min_normal_force' in r[0].reason

        # a bad pair is reported on /diagnostics, the next good one answered
        client.pub_wrench.publish(wrench_msg(load, 7_000_004_000, 'tool0'))
        status = client.last_status(lambda st: values(st)['frame_mismatch'] == '1')
        assert status.level == DiagnosticStatus.ERROR and "'tool0'" in status.message
        forces, friction, _ = client.answer(wrench=wrench_msg(load, 7_000_005_000))
        assert_answer(forces, friction, expected(PG, NG, load, s.with_changes(
            {'friction_coefficient': [0.9]})))
        # (the node's count of answers is what this client received: 9, or more where the
        # first pair was sent again)
        status = client.last_status(
            lambda st: values(st)['answered'] == str(len(client.forces)))
        assert status.level == DiagnosticStatus.OK
        assert proc.poll() is None
    finally:
        client.destroy()
    proc.send_signal(signal.SIGINT)
    rc = proc.wait(timeout=20)
    log.seek(0)
    text = log.read()
    assert rc == 0, text
    assert 'differs from contacts frame' in text      # logged, throttled
    assert f'grasp_friction_node package at {package}' in text   # the installed copy
    single = kind == 'venv-single'
    assert f"spinning in the {'SingleThreadedExecutor' if single else 'EventsExecutor'}" in text
    assert 'Traceback' not in text


@pytest.mark.parametrize('executor', EXECUTORS)
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_installed_executable_stops_cleanly_on_a_signal(context, namespace, executor, sig):
    proc = subprocess.Popen(
        [venv_executable(), '--executor', executor, '--ros-args', '-r', f'__ns:={namespace}'],
        env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL, text=True)
    client = Client(context, namespace)
    try:
        client.wait_for_graph()   # the node is up (maybe not spinning yet)
        proc.send_signal(sig)
        rc = proc.wait(timeout=20)
    finally:
        client.destroy()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = proc.stdout.read()
    proc.stdout.close()
    assert rc == 0, text
    assert 'Traceback' not in text and 'spinning in the' in text, text


STOP_MID_START_UP = """
import os, signal, sys, time
from grasp_friction_node import node
class StoppedMidStartUp(node.GraspFrictionNode):
    def __init__(self, **kwargs):
        os.kill(os.getpid(), signal.{sig})
        time.sleep(0.3)   # rclpy's handler would shut the context down from its thread now
        super().__init__(**kwargs)
node.GraspFrictionNode = StoppedMidStartUp
sys.exit(node.main(['grasp_friction_node', '--executor', '{executor}'] + sys.argv[1:]))
"""


@pytest.mark.parametrize('executor', EXECUTORS)
@pytest.mark.parametrize('sig', ['SIGINT', 'SIGTERM'])
def test_a_signal_during_start_up_stops_the_node_cleanly(namespace, executor, sig):
    # (a SIGTERM while the node was being made had exited 1 with an RCLError: the context
    # was shut down under its constructors)
    proc = subprocess.run(
        [sys.executable, '-c', STOP_MID_START_UP.format(sig=sig, executor=executor),
         '--ros-args', '-r', f'__ns:={namespace}'],
        env=ros_env(), capture_output=True, text=True, timeout=60)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert 'Traceback' not in text and 'spinning in the' in text


class _ShutDownWhileSpinning(SingleThreadedExecutor):
    """An executor whose context is shut down from outside right before its next wait."""

    def spin(self):
        if self._shut_down:
            rclpy.try_shutdown(context=self._context)
        raise RCLError('failed to initialize wait set: the given context is not valid')


@pytest.mark.parametrize('shut_down', [True, False])
def test_spin_takes_an_invalid_context_for_a_shutdown(context, shut_down):
    # rclpy's signal handler shuts the context down from its own thread, which can fall
    # between the executor's ok() and its next wait set
    executor = _ShutDownWhileSpinning(context=context)
    executor._shut_down = shut_down
    try:
        if shut_down:
            spin(executor, context)
            assert not context.ok()
        else:
            with pytest.raises(RCLError, match='context is not valid'):
                spin(executor, context)
    finally:
        executor.shutdown()


def test_executable_options():
    assert parse_options(['exe']).executor == EXECUTORS[0] == 'events'
    assert parse_options(['exe', '--executor', 'single', '--ros-args', '-p',
                          'mu:=0.7', '-r', '__ns:=/x']).executor == 'single'
    with pytest.raises(SystemExit) as exc:
        parse_options(['exe', '--executor', 'multi'])
    assert exc.value.code == 2


def test_make_executor_kinds(context):
    events = make_executor('events', context)
    single = make_executor('single', context)
    try:
        assert type(events).__name__ == 'EventsExecutor'   # this rclpy has it
        assert isinstance(single, SingleThreadedExecutor)
    finally:
        events.shutdown()
        single.shutdown()
    with pytest.raises(ValueError, match='executor must be one of events, single'):
        make_executor('multi', context)


def _wrench_fields(msg):
    h, f, m = msg.header, msg.wrench.force, msg.wrench.torque
    return repr((h.stamp.sec, h.stamp.nanosec, h.frame_id, f.x, f.y, f.z, m.x, m.y, m.z))


@pytest.mark.parametrize('frame', ['', 'object', 'ö/x', 'a' * 7, 'a' * 8, 'a' * 11])
def test_raw_wrench_is_read_as_rclpy_deserialises_it(frame):
    msg = wrench_msg([math.nan, -math.inf, -0.0, 1e308, 5e-324, -2.5], 0, frame)
    msg.header.stamp.sec, msg.header.stamp.nanosec = -7, 2**32 - 1   # bad stamps pass through
    raw = serialize_message(msg)
    assert _wrench_fields(wrench_stamped_from_cdr(raw)) == _wrench_fields(msg) \
        == _wrench_fields(deserialize_message(raw, WrenchStamped))
    # the same message in big-endian CDR, as another middleware may send it
    name = frame.encode() + b'\x00'
    end = 16 + len(name)
    big = (b'\x00\x00\x00\x00' + struct.pack('>iII', -7, 2**32 - 1, len(name)) + name
           + bytes((4 - end) % 8) + struct.pack('>6d', *wrench_array(msg)))
    assert _wrench_fields(wrench_stamped_from_cdr(big)) == _wrench_fields(msg)


def test_unreadable_raw_wrench_falls_back_and_never_raises():
    raw = serialize_message(wrench_msg([1.0, 2, 3, 4, 5, 6]))
    for bad in (raw[:20], b'\x00\x07' + raw[2:], b'', raw[:16] + b'\xff' * 60):
        with pytest.raises(MessageError):
            wrench_stamped_from_cdr(bad)
    assert _wrench_fields(_wrench_from_raw(raw)) == _wrench_fields(deserialize_message(
        raw, WrenchStamped))
    assert _wrench_from_raw(raw[:20]) == raw[:20]   # left for the pipeline to count invalid


def test_message_info_reaches_the_callback_in_either_convention():
    got = []
    cb = _WithInfo(lambda msg, info: got.append((msg, info)))
    cb('m1', {'publication_sequence_number': 1})   # SingleThreadedExecutor
    cb(('m2', {'publication_sequence_number': 2}))   # EventsExecutor of rclpy 7.1.6
    assert got == [('m1', {'publication_sequence_number': 1}),
                   ('m2', {'publication_sequence_number': 2})]


def test_spin_returns_when_the_context_shuts_down(context, executor):
    node = rclpy.create_node('spinner', context=context)
    ex = make_executor(executor, context)
    ex.add_node(node)
    ticks = []

    def tick():
        ticks.append(1)
        if len(ticks) == 3:
            rclpy.try_shutdown(context=context)

    node.create_timer(0.01, tick)
    try:
        spin(ex, context)
    except ExternalShutdownException:
        pass
    finally:
        ex.shutdown()
        node.destroy_node()
    assert len(ticks) == 3 and not context.ok()


def test_installed_executable_rejects_bad_params_file(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('grasp_friction_node:\n  ros__parameters:\n'
                   '    min_normal_force: 50.0\n    max_normal_force: 10.0\n')
    proc = subprocess.run([venv_executable(), '--ros-args', '--params-file', str(bad)],
                          env=ros_env(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert 'max_normal_force (10 N) must exceed min_normal_force (50 N)' in proc.stderr


@pytest.mark.parametrize('body, reason', [
    # rcl passes an empty list on as no value: it had ended in a TypeError traceback
    ('friction_coefficient: []', 'friction_coefficient must be a number or a list of 1 or 3'),
    ('joint_names: []', 'joint_names must be a list of 3 names, got None'),
    # rcl cannot parse a list of mixed types: an RCLInvalidROSArgsError traceback before
    ('friction_coefficient: [1, 0.5, 0.5]', 'Sequence should be of same type'),
])
def test_installed_executable_malformed_params_file_is_one_line(tmp_path, body, reason):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(f'grasp_friction_node:\n  ros__parameters:\n    {body}\n')
    proc = subprocess.run([venv_executable(), '--ros-args', '--params-file', str(bad)],
                          env=ros_env(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stderr
    assert reason in proc.stderr and 'Traceback' not in proc.stderr, proc.stderr


def test_messages_dropped_in_the_queue_are_counted(context, namespace, executor):
    """A burst into a depth-1 queue: every message is either processed or counted dropped."""
    node, client = start(context, namespace, executor=executor, qos_depth=1,
                         publish_markers=False)
    c = node.pipeline.counters
    try:
        client.pub_contacts.publish(pose_array(PG, NG, 0))
        client.pub_wrench.publish(wrench_msg([0.0, 0.0, -1.0, 0, 0, 0]))
        assert client.spin_until(lambda: c.received_wrench == 1)   # the sequence starts
        burst = 41
        for k in range(1, burst):
            client.pub_wrench.publish(wrench_msg([0.0, 0.0, -1.0 - 0.01 * k, 0, 0, 0]))
        assert client.spin_until(
            lambda: c.received_wrench + node.dropped['external_wrench'] == burst)
        client.spin_for(0.5)
        assert c.received_wrench + node.dropped['external_wrench'] == burst
        assert node.dropped['external_wrench'] > 0 and node.dropped['contacts'] == 0
        status = client.last_status(lambda s: values(s)['dropped_wrench'] != '0')
        assert values(status)['dropped_wrench'] == str(node.dropped['external_wrench'])
    finally:
        client.destroy()
        node.destroy_node()


def test_friction_wrenches_and_markers_only_while_subscribed(context, namespace):
    node = GraspFrictionNode(context=context, namespace=namespace)
    other = rclpy.create_node('forces_only', namespace=namespace, context=context)
    forces = []
    sub = other.create_subscription(Float64MultiArray, 'normal_forces', forces.append, 10)
    pubs = (other.create_publisher(PoseArray, 'contacts', 10),
            other.create_publisher(WrenchStamped, 'external_wrench', 10))
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    ex.add_node(other)

    def spin_until(cond):
        end = time.monotonic() + TIMEOUT
        while not cond() and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        return cond()

    try:
        assert spin_until(lambda: sub.get_publisher_count() and node._pub_forces
                          .get_subscription_count() and all(p.get_subscription_count()
                                                            for p in pubs))
        pubs[0].publish(pose_array(PG, NG))
        pubs[1].publish(wrench_msg([0, 0, -2.0, 0, 0, 0]))
        assert spin_until(lambda: forces)
        assert node._friction_msgs[0].header.frame_id == ''   # never filled: nobody listened
        assert node._markers_msg is None
        np.testing.assert_allclose(forces[0].data, expected(PG, NG, [0, 0, -2.0, 0, 0, 0])
                                   .normal_forces, rtol=1e-9)
    finally:
        ex.shutdown()
        other.destroy_node()
        node.destroy_node()
