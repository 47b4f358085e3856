"""
The bag replay: equal to the live node, both storages, and every bad input refused cleanly.

The live node runs in-process on real rclpy and Fast DDS (a Context per test, a domain
of this module's own, localhost discovery, a namespace per test) and is fed the very
messages of the bag, one at a time in the bag's order; the replay of that bag must give
the same outputs to 1e-9, with the same stamps, frames and counts.
"""

import math
import os
import time
import uuid

from geometry_msgs.msg import PoseArray, WrenchStamped
from grasp_friction_node import cli, Grasp, SingularGraspError
from grasp_friction_node import messages as gm
from grasp_friction_node import pipeline
from grasp_friction_node import replay as replay_module
from grasp_friction_node.node import GraspFrictionNode
from grasp_friction_node.replay import read_outputs, replay, ReplayError, Topics
from grasp_friction_node.scenario import generate, quaternion_from_z_axis, write_bag
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64MultiArray
import yaml

#: This module's ROS domain (201..231: test.sh uses 1..100, test_node 101..200).
DOMAIN = 201 + os.getpid() % 31
TIMEOUT = 30.0
TS = get_typestore(Stores.ROS2_JAZZY)
TYPES = gm.MessageTypes.from_typestore(TS)
POSE_ARRAY = 'geometry_msgs/msg/PoseArray'
CLOUD = 'sensor_msgs/msg/PointCloud2'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
RCLPY_TYPES = {POSE_ARRAY: PoseArray, CLOUD: PointCloud2, WRENCH: WrenchStamped}
#: A short recording in which every pair is feasible (the solver's fast path).
GENTLE = {'duration': 1.0, 'rate': 50.0, 'contacts_rate': 25.0, 'tilt_deg': 20.0,
          'shake_accel': 3.0}


# -- building bags --------------------------------------------------------------------------

def pose_array(points, normals, stamp_ns, frame='object'):
    """Return a rosbags PoseArray whose orientations' z axes are ``normals``."""
    t = TS.types
    poses = [t['geometry_msgs/msg/Pose'](
        position=t['geometry_msgs/msg/Point'](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=t['geometry_msgs/msg/Quaternion'](
            x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))
        for p, q in zip(points, quaternion_from_z_axis(normals))]
    return t[POSE_ARRAY](header=gm.build_header(TYPES, stamp_ns, frame), poses=poses)


def point_cloud(points, normals, stamp_ns, frame='object'):
    """Return a rosbags PointCloud2 (PCL-aligned float32 layout) of the contacts."""
    t = TS.types
    fields, step = gm.point_cloud2_fields('pcl')
    return t[CLOUD](
        header=gm.build_header(TYPES, stamp_ns, frame), height=1, width=len(points),
        fields=[t['sensor_msgs/msg/PointField'](name=n, offset=o, datatype=d, count=1)
                for n, o, d in fields],
        is_bigendian=False, point_step=step, row_step=step * len(points),
        data=np.frombuffer(gm.point_cloud2_data(points, normals, 'pcl'), np.uint8),
        is_dense=True)


def wrench(w, stamp_ns, frame='object'):
    """Return a rosbags WrenchStamped ``(f; m)``."""
    return gm.build_wrench_stamped(TYPES, gm.build_header(TYPES, stamp_ns, frame), w)


def write_messages(path, items, storage='mcap', topics=None):
    """Write ``[(topic, msgtype, receive ns, rosbags message or raw bytes)]`` as a bag."""
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, msgtype in (topics or []):
            conns[topic] = w.add_connection(topic, msgtype, typestore=TS)
        for topic, msgtype, t_ns, msg in items:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=TS)
            raw = msg if isinstance(msg, (bytes, bytearray)) else TS.serialize_cdr(msg, msgtype)
            w.write(conns[topic], t_ns, raw)
    return path


def singular_geometry():
    """Return contacts whose tangent planes meet in a line (Theorem 1 fails)."""
    points = np.array([[0.03, 0.0, 0.0], [0.0, 0.03, 0.0], [-0.03, 0.0, 0.0]])
    q = np.array([0.0, -0.06, 0.0])   # every in-plane tangent line passes through q
    d = q - points
    normals = np.stack([-d[:, 1], d[:, 0], np.zeros(3)], axis=1)
    with pytest.raises(SingularGraspError):
        Grasp(points, normals)
    return points, normals


def eventful_items(contacts_type='pose_array', flip=False):
    """
    Return the scenario's messages plus every kind of event the pipeline handles.

    Moving contacts (a new basis), a NaN wrench, a wrench in another frame, a stale
    wrench, collinear and singular contacts, and loads far beyond the force limit.
    """
    sc = generate(duration=0.6, rate=100.0, contacts_rate=25.0, seed=3, tilt_deg=20.0,
                  shake_accel=3.0)
    make = point_cloud if contacts_type == 'point_cloud2' else pose_array
    msgtype = CLOUD if contacts_type == 'point_cloud2' else POSE_ARRAY
    sign = -1.0 if flip else 1.0
    moved = sc.points + np.array([0.002, -0.001, 0.003])
    c = math.cos(0.2)
    rot = np.array([[c, -math.sin(0.2), 0], [math.sin(0.2), c, 0], [0, 0, 1]])
    moved_normals = sc.normals @ rot.T
    sing_p, sing_n = singular_geometry()
    line_p = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]])
    contacts_at = {int(s): k for k, s in enumerate(sc.contacts_stamps_ns)}
    items = []
    for k, stamp in enumerate(sc.stamps_ns.tolist()):
        load = sc.wrenches[k].copy()
        frame = 'object'
        wstamp = stamp
        if k == 8:
            load[2] = float('nan')
        elif k == 16:
            frame = 'tool0'
        elif k == 21:
            wstamp = stamp - 200_000_000     # 0.2 s old: stale
        elif k in (44, 45):
            load *= 60.0                     # beyond max_normal_force: infeasible
        items.append(('/external_wrench', WRENCH, stamp + 200_000, wrench(load, wstamp, frame)))
        if stamp in contacts_at:
            j = contacts_at[stamp]
            points, normals = (moved, moved_normals) if j >= 3 else (sc.points, sc.normals)
            if j == 6:
                points, normals = line_p, sc.normals
            elif j == 8:
                points, normals = sing_p, sing_n
            items.append(('/contacts', msgtype, stamp + 400_000,
                          make(points, sign * normals, stamp)))
    return items


# -- the live node --------------------------------------------------------------------------

@pytest.fixture
def context():
    """Give a test its own initialised rclpy Context on this module's domain."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def run_live(context, bag, msg_class=PoseArray, **params):
    """Feed every message of ``bag`` to the in-process node, one at a time; return outputs."""
    namespace = f'/replay_{uuid.uuid4().hex[:10]}'
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = GraspFrictionNode(context=context, namespace=namespace,
                             parameter_overrides=overrides)
    client = rclpy.create_node(f'feeder_{uuid.uuid4().hex[:8]}', namespace=namespace,
                               context=context)
    qos = QoSProfile(depth=1000)
    pubs = {'/contacts': client.create_publisher(msg_class, 'contacts', qos),
            '/external_wrench': client.create_publisher(WrenchStamped, 'external_wrench', qos)}
    forces, friction = [], [[], [], []]
    subs = [client.create_subscription(Float64MultiArray, 'normal_forces', forces.append, qos)]
    for i in range(3):
        subs.append(client.create_subscription(
            WrenchStamped, f'friction_wrench/finger_{i + 1}', friction[i].append, qos))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(client)

    def spin_until(cond):
        end = time.monotonic() + TIMEOUT
        while not cond():
            assert time.monotonic() < end, 'timed out waiting for the node'
            executor.spin_once(timeout_sec=0.01)

    try:
        spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values())
                   and all(s.get_publisher_count() >= 1 for s in subs))
        counters = node.pipeline.counters
        with Reader(bag) as reader:
            for conn, _, raw in reader.messages():
                msg = deserialize_message(bytes(raw), RCLPY_TYPES[conn.msgtype])
                before = counters.received_contacts + counters.received_wrench
                pubs[conn.topic].publish(msg)
                spin_until(lambda: counters.received_contacts + counters.received_wrench > before)
        spin_until(lambda: len(forces) == counters.answered
                   and all(len(f) == counters.answered for f in friction))
        return {
            'counters': counters.as_dict(),
            'normal_forces': np.array([m.data for m in forces], dtype=float).reshape(-1, 3),
            'labels': [m.layout.dim[0].label for m in forces[:1]],
            'friction_wrenches': np.array(
                [[[w.wrench.force.x, w.wrench.force.y, w.wrench.force.z, w.wrench.torque.x,
                   w.wrench.torque.y, w.wrench.torque.z] for w in (f[k] for f in friction)]
                 for k in range(len(forces))], dtype=float).reshape(-1, 3, 6),
            'stamps': [gm.stamp_to_ns(friction[0][k].header.stamp) for k in range(len(forces))],
            'frames': {f[k].header.frame_id for f in friction for k in range(len(forces))},
        }
    finally:
        executor.shutdown()
        client.destroy_node()
        node.destroy_node()


def labels_of(bag):
    """Return the layout labels of the first normal_forces message of a bag."""
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic == '/normal_forces':
                return [TS.deserialize_cdr(raw, conn.msgtype).layout.dim[0].label]
    return []


def assert_same(live, summary, out_bag):
    got = read_outputs(out_bag)
    assert summary.counters == live['counters']
    assert len(got['normal_forces']) == len(live['normal_forces']) == summary.pairs > 0
    np.testing.assert_allclose(got['normal_forces'], live['normal_forces'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got['friction_wrenches'], live['friction_wrenches'], rtol=0,
                               atol=1e-9)
    assert got['friction_stamp_ns'].tolist() == live['stamps']
    assert {got['frame_id']} == live['frames']
    assert labels_of(out_bag) == live['labels']


# -- equal to the live node ---------------------------------------------------------------------

def test_replay_equals_live_node_pose_array_mcap(context, tmp_path):
    bag = write_messages(tmp_path / 'in', eventful_items(), 'mcap')
    live = run_live(context, bag)
    summary = replay(bag, tmp_path / 'out', chunk=16)   # many chunks: state carried over
    assert_same(live, summary, tmp_path / 'out')
    c = summary.counters
    # Every kind of event happened; every feasible pair was answered from the batch, the
    # infeasible ones (best effort) by the pipeline's own solve.
    assert c['invalid'] >= 2 and c['singular'] >= 1 and c['frame_mismatch'] >= 1
    assert c['stale'] >= 1 and c['infeasible_solves'] >= 1 and c['waiting'] >= 1
    assert summary.single == c['infeasible_solves']
    assert summary.batched == c['answered'] + c['infeasible'] - c['infeasible_solves']
    assert summary.storage == 'mcap'


def test_replay_equals_live_node_point_cloud_sqlite_params_file(context, tmp_path):
    params = {'friction_coefficient': [0.6, 0.5, 0.45], 'safety_factor': 1.25,
              'max_normal_force': 60.0, 'min_normal_force': 0.5, 'on_infeasible': 'none',
              'contacts_type': 'point_cloud2', 'normals_point_into_object': False,
              'stamp_tolerance': 0.02, 'joint_names': ['thumb', 'index', 'middle']}
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump({'grasp_friction_node': {'ros__parameters': params}}))
    bag = write_messages(tmp_path / 'in', eventful_items('point_cloud2', flip=True), 'sqlite3')
    live = run_live(context, bag, PointCloud2, **params)
    summary = replay(bag, tmp_path / 'out', settings=cli_settings(['--params-file', str(path)]))
    assert_same(live, summary, tmp_path / 'out')
    rc = cli.main(['replay', str(bag), '-o', str(tmp_path / 'cli'), '--params-file', str(path),
                   '-q'])
    assert rc == 0
    a, b = read_outputs(tmp_path / 'out'), read_outputs(tmp_path / 'cli')
    assert np.array_equal(a['normal_forces'], b['normal_forces'])
    assert live['labels'] == ['thumb,index,middle']
    assert summary.counters['infeasible'] >= 1    # computed, not published ('none')
    assert summary.single == summary.counters['infeasible_solves']
    assert summary.storage == 'sqlite3'
    assert list((tmp_path / 'out').glob('*.db3'))


def cli_settings(argv):
    """Return the settings the CLI makes of parameter flags (via ``replay`` parsing)."""
    from grasp_friction_node.cli import _settings, build_parser
    return _settings(build_parser().parse_args(['replay', 'x', '-o', 'y'] + argv))


# -- storages, options, outputs -------------------------------------------------------------

@pytest.fixture(scope='module')
def scenario_bags(tmp_path_factory):
    """Write a short, gentle scenario (1 s, all pairs feasible) as mcap and sqlite3 bags."""
    root = tmp_path_factory.mktemp('bags')
    sc = generate(**GENTLE)
    for storage in ('mcap', 'sqlite3'):
        write_bag(sc, root / storage, storage=storage)
    return root


def test_mcap_and_sqlite3_give_identical_outputs_and_convert(scenario_bags, tmp_path):
    a = replay(scenario_bags / 'mcap', tmp_path / 'a')
    b = replay(scenario_bags / 'sqlite3', tmp_path / 'b')
    c = replay(scenario_bags / 'sqlite3', tmp_path / 'c', storage='mcap')
    assert (a.storage, b.storage, c.storage) == ('mcap', 'sqlite3', 'mcap')
    assert list((tmp_path / 'a').glob('*.mcap')) and list((tmp_path / 'b').glob('*.db3'))
    outs = [read_outputs(tmp_path / name) for name in 'abc']
    for other in outs[1:]:
        assert np.array_equal(other['normal_forces'], outs[0]['normal_forces'])
        assert np.array_equal(other['friction_wrenches'], outs[0]['friction_wrenches'])
    assert a.pairs == len(outs[0]['normal_forces']) > 0
    assert a.written_messages == 4 * a.pairs
    with Reader(tmp_path / 'a') as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            '/normal_forces': 'std_msgs/msg/Float64MultiArray',
            '/friction_wrench/finger_1': WRENCH, '/friction_wrench/finger_2': WRENCH,
            '/friction_wrench/finger_3': WRENCH}


def test_outputs_equal_the_library_on_each_pair(scenario_bags, tmp_path):
    """Each written answer is the library's solve of its contacts and load (node defaults)."""
    summary = replay(scenario_bags / 'mcap', tmp_path / 'out', csv=tmp_path / 't.csv')
    out = read_outputs(tmp_path / 'out')
    rows = np.genfromtxt(tmp_path / 't.csv', delimiter=',', names=True, dtype=None,
                         encoding='utf-8')
    published = rows[rows['published'] == 1]
    assert len(published) == summary.pairs == len(out['normal_forces'])
    sc = generate(**GENTLE)
    c = gm.contacts_from_pose_array(pose_array(sc.points, sc.normals, 1))
    grasp = Grasp(c.points, c.normals)
    # The load of a pair is the latest wrench received before the message completing it.
    received = sc.stamps_ns + 300_000    # write_bag's default wrench delay
    for k in range(0, len(published), 7):
        stamp = int(published['stamp_ns'][k])
        latest = np.searchsorted(received, published['receive_time_ns'][k], side='right') - 1
        want = grasp.min_normal_forces(sc.wrenches[latest], 0.5, max_force=100.0)
        np.testing.assert_allclose(out['normal_forces'][k], want.normal_forces, atol=1e-9)
        np.testing.assert_allclose(out['friction_wrenches'][k], want.friction_wrenches,
                                   atol=1e-9)
        assert out['friction_stamp_ns'][k] == stamp
        assert published['required_mu'][k] == pytest.approx(want.required_mu, abs=1e-9)


def test_csv_and_plot_are_written(scenario_bags, tmp_path):
    out = tmp_path / 'run'
    rc = cli.main(['replay', str(scenario_bags / 'mcap'), '-o', str(out), '--csv', '--plot',
                   '-q'])
    assert rc == 0
    csv_path, png = tmp_path / 'run.csv', tmp_path / 'run.png'
    header = csv_path.read_text().splitlines()[0].split(',')
    assert header[:5] == ['time_s', 'receive_time_ns', 'stamp_ns', 'trigger', 'outcome']
    assert 'friction_use_3' in header and 'required_mu' in header
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20_000


def test_parameter_flags_override_the_params_file(scenario_bags, tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    friction_coefficient: [0.9]\n'
                    '    max_normal_force: 80.0\n')
    s = cli_settings(['--params-file', str(path), '--friction-coefficient', '0.3', '0.4',
                      '0.5'])
    assert s.friction_coefficient == (0.3, 0.4, 0.5) and s.max_normal_force == 80.0
    a = replay(scenario_bags / 'mcap', tmp_path / 'a', settings=s)
    b = replay(scenario_bags / 'mcap', tmp_path / 'b')
    fa, fb = read_outputs(tmp_path / 'a'), read_outputs(tmp_path / 'b')
    assert a.pairs == b.pairs
    assert np.abs(fa['normal_forces'] - fb['normal_forces']).max() > 0.1


def test_topic_names_are_options(scenario_bags, tmp_path):
    sc = generate(**GENTLE)
    bag = tmp_path / 'robot'
    write_bag(sc, bag, contacts_topic='/hand/contacts', wrench_topic='/hand/wrench')
    rc = cli.main(['replay', str(bag), '-o', str(tmp_path / 'out'), '-q', '--contacts-topic',
                   '/hand/contacts', '--wrench-topic', 'hand/wrench', '--normal-forces-topic',
                   'gripper/commands', '--friction-wrench-prefix', '/hand/friction_'])
    assert rc == 0
    got = read_outputs(tmp_path / 'out', Topics(normal_forces='gripper/commands',
                                                friction_wrench='/hand/friction_'))
    assert len(got['normal_forces']) > 0
    assert len(got['friction_wrenches']) == len(got['normal_forces'])


def test_summary_and_progress_bar(scenario_bags, tmp_path, capsys):
    rc = cli.main(['replay', str(scenario_bags / 'sqlite3'), '-o', str(tmp_path / 'o'),
                   '--progress'])
    assert rc == 0
    out, err = capsys.readouterr()
    assert '\r' in err and '100.0%' in err
    summary = replay(scenario_bags / 'sqlite3', tmp_path / 'o2')
    assert f'messages    {summary.messages} read' in out
    assert f'pairs       {summary.pairs} answered, {summary.infeasible} infeasible, ' \
           f'{summary.invalid} invalid' in out


# -- bad input: clear message, non-zero exit, nothing left behind ----------------------------

def run_bad(argv, capsys):
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('grasp-friction replay: error: '), err
    assert 'Traceback' not in err
    return lines[0]


def assert_nothing_left(directory, *names):
    for name in names:
        assert not (directory / name).exists(), name
    leftovers = [p.name for p in directory.iterdir() if p.name.endswith('.partial')]
    assert leftovers == []


def test_missing_bag(tmp_path, capsys):
    msg = run_bad(['replay', str(tmp_path / 'nope'), '-o', str(tmp_path / 'out')], capsys)
    assert 'does not exist' in msg
    assert_nothing_left(tmp_path, 'out')


def test_directory_without_metadata(tmp_path, capsys):
    (tmp_path / 'notabag').mkdir()
    msg = run_bad(['replay', str(tmp_path / 'notabag'), '-o', str(tmp_path / 'out')], capsys)
    assert 'not a rosbag2 bag' in msg
    assert_nothing_left(tmp_path, 'out')


@pytest.mark.parametrize('damage', ['metadata', 'truncated_mcap', 'garbage_db3'])
def test_corrupt_bag(scenario_bags, tmp_path, capsys, damage):
    import shutil
    storage = 'sqlite3' if damage == 'garbage_db3' else 'mcap'
    bag = tmp_path / 'bag'
    shutil.copytree(scenario_bags / storage, bag)
    if damage == 'metadata':
        (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
    elif damage == 'truncated_mcap':
        f = next(bag.glob('*.mcap'))
        data = f.read_bytes()
        f.write_bytes(data[:len(data) // 2])
    else:
        f = next(bag.glob('*.db3'))
        f.write_bytes(b'this is not an sqlite database' * 100)
    msg = run_bad(['replay', str(bag), '-o', str(tmp_path / 'out'), '--csv', '--plot'], capsys)
    assert 'corrupt' in msg
    assert_nothing_left(tmp_path, 'out', 'out.csv', 'out.png')


def test_corrupt_message_after_output_was_written(tmp_path):
    """A message that does not decode, after whole chunks were solved and written."""
    items = eventful_items()
    bad = 2 * len(items) // 3
    topic, msgtype, t_ns, msg = items[bad]
    raw = bytes(TS.serialize_cdr(msg, msgtype))
    items[bad] = (topic, msgtype, t_ns, raw[:len(raw) // 3])
    bag = write_messages(tmp_path / 'in', items)
    with pytest.raises(ReplayError,
                       match=rf'message {bad + 1} on /.* cannot be decoded .*corrupt'):
        replay(bag, tmp_path / 'out', csv=tmp_path / 'out.csv', chunk=8)
    assert_nothing_left(tmp_path, 'out', 'out.csv')


def test_missing_topic(tmp_path, capsys):
    items = [i for i in eventful_items() if i[0] == '/external_wrench']
    bag = write_messages(tmp_path / 'in', items)
    msg = run_bad(['replay', str(bag), '-o', str(tmp_path / 'out')], capsys)
    assert "no contacts topic '/contacts'" in msg and '/external_wrench' in msg
    msg = run_bad(['replay', str(bag), '-o', str(tmp_path / 'out'), '--wrench-topic', 'ft'],
                  capsys)
    assert "no contacts topic '/contacts'" in msg
    assert_nothing_left(tmp_path, 'out')


def test_unexpected_types(tmp_path, capsys):
    bag = write_messages(tmp_path / 'cloud', eventful_items('point_cloud2'))
    msg = run_bad(['replay', str(bag), '-o', str(tmp_path / 'out')], capsys)
    assert ("'/contacts' has type sensor_msgs/msg/PointCloud2, expected "
            'geometry_msgs/msg/PoseArray') in msg and '--contacts-type point_cloud2' in msg
    forces = TYPES.Float64MultiArray(layout=TYPES.MultiArrayLayout(dim=[], data_offset=0),
                                     data=np.zeros(6))
    items = [i for i in eventful_items() if i[0] == '/contacts']
    items.append(('/external_wrench', 'std_msgs/msg/Float64MultiArray', 1, forces))
    bag = write_messages(tmp_path / 'wrongwrench', items)
    msg = run_bad(['replay', str(bag), '-o', str(tmp_path / 'out')], capsys)
    assert "'/external_wrench' has type std_msgs/msg/Float64MultiArray, expected " \
           'geometry_msgs/msg/WrenchStamped' in msg
    assert_nothing_left(tmp_path, 'out')


def test_existing_output_path_is_refused(scenario_bags, tmp_path, capsys):
    (tmp_path / 'out').mkdir()
    (tmp_path / 'out' / 'keep.txt').write_text('mine')
    msg = run_bad(['replay', str(scenario_bags / 'mcap'), '-o', str(tmp_path / 'out')], capsys)
    assert 'already exists' in msg
    assert (tmp_path / 'out' / 'keep.txt').read_text() == 'mine'
    (tmp_path / 'x.csv').write_text('mine')
    msg = run_bad(['replay', str(scenario_bags / 'mcap'), '-o', str(tmp_path / 'new'),
                   '--csv', str(tmp_path / 'x.csv')], capsys)
    assert 'x.csv already exists' in msg
    assert (tmp_path / 'x.csv').read_text() == 'mine'
    assert_nothing_left(tmp_path, 'new')


def test_empty_bag(tmp_path, capsys):
    bag = write_messages(tmp_path / 'empty', [], topics=[('/contacts', POSE_ARRAY),
                                                         ('/external_wrench', WRENCH)])
    msg = run_bad(['replay', str(bag), '-o', str(tmp_path / 'out')], capsys)
    assert 'has no messages on /contacts and /external_wrench' in msg
    bare = write_messages(tmp_path / 'bare', [])
    msg = run_bad(['replay', str(bare), '-o', str(tmp_path / 'out')], capsys)
    assert 'no contacts topic' in msg and 'its topics: none' in msg
    assert_nothing_left(tmp_path, 'out')


def test_bad_parameters_and_nothing_to_write(scenario_bags, tmp_path, capsys):
    msg = run_bad(['replay', str(scenario_bags / 'mcap'), '-o', str(tmp_path / 'out'),
                   '--safety-factor', '0.5'], capsys)
    assert 'safety_factor must be >= 1' in msg
    path = tmp_path / 'p.yaml'
    path.write_text('grasp_friction_node:\n  ros__parameters:\n    frictoin: 0.4\n')
    msg = run_bad(['replay', str(scenario_bags / 'mcap'), '-o', str(tmp_path / 'out'),
                   '--params-file', str(path)], capsys)
    assert "unknown parameter 'frictoin'" in msg
    msg = run_bad(['replay', str(scenario_bags / 'mcap')], capsys)
    assert 'nothing to write' in msg
    # values the node refuses for their type, and what it cannot parse (each had been
    # accepted, or ended in a traceback)
    for body, reason in (('safety_factor: 2', 'safety_factor is 2 of type INTEGER, the node '
                                              'expects type DOUBLE (write 2.0)'),
                         ('joint_names: abc', "joint_names is 'abc', the node expects type "
                                              'STRING_ARRAY'),
                         ('joint_names: 5', 'joint_names is 5'),
                         ('qos_depth: 10.0', 'the node expects type INTEGER'),
                         ('friction_coefficient: [1, 0.5, 0.5]', 'mixes types'),
                         ('friction_coefficient: null', 'must be a number or a list'),
                         (f'safety_factor: {10 ** 400}', 'of type INTEGER')):
        path.write_text(f'grasp_friction_node:\n  ros__parameters:\n    {body}\n')
        msg = run_bad(['replay', str(scenario_bags / 'mcap'), '-o', str(tmp_path / 'out'),
                       '--params-file', str(path)], capsys)
        assert reason in msg and len(msg) < 300, msg
    path.write_bytes(b'\xff\xfe\x00grasp_friction_node:\n')
    msg = run_bad(['replay', str(scenario_bags / 'mcap'), '-o', str(tmp_path / 'out'),
                   '--params-file', str(path)], capsys)
    assert 'is not UTF-8 text' in msg
    # what the node accepts, the replay does too: a dynamically typed friction_coefficient
    for body in ('friction_coefficient: 0.5', 'friction_coefficient: [1, 1, 1]'):
        path.write_text(f'grasp_friction_node:\n  ros__parameters:\n    {body}\n')
        assert replay_module.make_settings(path).friction_coefficient in ((0.5,), (1, 1, 1))
    assert_nothing_left(tmp_path, 'out')


# -- the fast paths: the same as rosbags, the same as the pipeline ------------------------

def wrench_variants():
    """Return rosbags WrenchStamped messages of every frame length and odd values."""
    rng = np.random.default_rng(7)
    out = []
    for n in range(0, 13):
        frame = 'abcdefghijklm'[:n]
        stamp = int(rng.integers(0, 2 ** 31)) * 1_000_000_000 + int(rng.integers(0, 10 ** 9))
        out.append(wrench(rng.normal(size=6) * 10.0 ** rng.integers(-3, 4), stamp, frame))
    out.append(wrench([float('nan'), 1, 2, 3, 4, float('inf')], 5, 'object'))
    out.append(wrench([-0.0, 1e-310, -1e308, 3, 4, 5], 0, 'wörld/ünïcode'))
    out.append(wrench([1e100, -1e100, 0, 0, 0, 1e100], 0, 'object'))      # the limit: valid
    out.append(wrench([0, 0, 0, 0, 0, -1.0000000000000002e100], 0, 'object'))
    m = wrench([1, 2, 3, 4, 5, 6], 0, 'object')
    m.header.stamp.sec, m.header.stamp.nanosec = -7, 1_999_999_999   # not a valid stamp
    out.append(m)
    return out


def test_wrench_decoder_equals_rosbags():
    msgs = wrench_variants()
    raws = [bytes(TS.serialize_cdr(m, WRENCH)) for m in msgs]
    # Fast-CDR's bytes (its alignment padding is not zero) decode the same
    raws += [bytes(serialize_message(deserialize_message(r, WrenchStamped))) for r in raws[:13]]
    # other layouts are left to rosbags: big-endian, trailing bytes, truncated, garbage
    other = [bytes(TS.serialize_cdr(msgs[3], WRENCH, little_endian=False)),
             raws[3] + b'\0\0\0', raws[4][:-8], raws[5][:15], b'\x00\x01\x00\x00' * 20]
    dec = replay_module.decode_wrench_stamped(raws + other)
    assert dec.decoded.tolist() == [True] * len(raws) + [False] * len(other)
    for k, raw in enumerate(raws):
        m = TS.deserialize_cdr(raw, WRENCH)
        f, q = m.wrench.force, m.wrench.torque
        np.testing.assert_array_equal(dec.values[k], [f.x, f.y, f.z, q.x, q.y, q.z])
        assert (dec.sec[k], dec.nanosec[k]) == (m.header.stamp.sec, m.header.stamp.nanosec)
        assert dec.frames[k] == m.header.frame_id
        accepted = True
        try:
            gm.wrench_from_msg(m)
        except gm.MessageError:
            accepted = False
        assert dec.valid[k] == accepted     # what the pipeline accepts
        if accepted:
            assert dec.stamp_ns[k] == gm.wrench_from_msg(m).stamp_ns
    assert np.isnan(dec.values[len(raws):]).all()


@pytest.mark.parametrize('contacts_type', ['pose_array', 'point_cloud2'])
def test_header_stamp_of_contacts_equals_rosbags(contacts_type):
    make = point_cloud if contacts_type == 'point_cloud2' else pose_array
    msgtype = CLOUD if contacts_type == 'point_cloud2' else POSE_ARRAY
    sc = generate(**GENTLE)
    for stamp, frame in ((0, 'object'), (1_234_567_890_987_654_321, ''), (5, 'a/b/c/d')):
        msg = make(sc.points, sc.normals, stamp, frame)
        raw = bytes(TS.serialize_cdr(msg, msgtype))
        assert replay_module.header_stamp(raw) == (msg.header.stamp.sec,
                                                   msg.header.stamp.nanosec)
        assert replay_module.header_stamp(bytes(TS.serialize_cdr(
            msg, msgtype, little_endian=False))) is None


def test_output_encoder_is_byte_exact_with_rosbags():
    rng = np.random.default_rng(3)
    for joints in (('finger_1', 'finger_2', 'finger_3'), ('t', 'index', 'a_long_joint_name')):
        enc = replay_module._Encoder(TS, joints)
        layout = gm.normal_forces_layout(TYPES, joints)
        forces = rng.normal(size=(50, 3)) * 30
        forces[0] = [-0.0, float('inf'), 5e-324]
        rows = replay_module._split(enc.normal_forces(forces))
        for f, raw in zip(forces, rows):
            assert raw == bytes(TS.serialize_cdr(gm.build_normal_forces(TYPES, layout, f),
                                                 'std_msgs/msg/Float64MultiArray'))
    for frame in ('', 'o', 'object', 'seven77', 'eight888', 'a/much/longer/frame_id'):
        stamps = rng.integers(0, 2 ** 31 * 10 ** 9, size=20)
        w = rng.normal(size=(20, 6))
        rows = replay_module._split(enc.wrench_stamped(stamps, frame, w))
        for s, v, raw in zip(stamps, w, rows):
            assert raw == bytes(TS.serialize_cdr(wrench(v, int(s), frame), WRENCH))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_batched_bag_writer_equals_rosbags_message_by_message(tmp_path, storage):
    """The batched writer's files equal rosbags' ``Writer.write`` ones, byte for byte."""
    enc = replay_module._Encoder(TS, ('a', 'b', 'c'))
    rng = np.random.default_rng(1)
    topics = [('/normal_forces', 'std_msgs/msg/Float64MultiArray')] + [
        (f'/friction_wrench/finger_{i}', WRENCH) for i in (1, 2, 3)]
    batches, k = [], 0
    for size in (1, 7, 4000, 1, 2500, 3000):     # ~3.9 MB: several mcap chunks
        t = (1_700_000_000_000_000_000 + 1000 * np.arange(k, k + size)).tolist()
        k += size
        stamps = np.array(t) - 5
        w = rng.normal(size=(size, 3, 6))
        columns = [enc.normal_forces(rng.normal(size=(size, 3)))]
        columns += [enc.wrench_stamped(stamps, 'object', w[:, i]) for i in range(3)]
        if size == 2500:     # two frames: columns of bytes
            columns[1:] = [replay_module._split(c) for c in columns[1:]]
            for i in range(3):
                columns[i + 1][::3] = replay_module._split(
                    enc.wrench_stamped(stamps[::3], 'tool0_other', w[::3, i]))
        batches.append((t, columns))
    for batched in (False, True):
        bag = replay_module._OutputBag(tmp_path / str(batched) / 'bag', storage, topics,
                                       batched=batched)
        assert (bag._write is replay_module._write_records) == (not batched)
        for t, columns in batches:
            bag.write(t, columns)
        bag.close()
    a, b = tmp_path / 'False' / 'bag', tmp_path / 'True' / 'bag'
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    for name in names:
        if name.endswith('.db3'):
            import sqlite3
            rows = [sqlite3.connect(d / name).execute(
                'SELECT id, topic_id, timestamp, data FROM messages ORDER BY id').fetchall()
                for d in (a, b)]
            assert rows[0] == rows[1] and len(rows[0]) == 4 * k
        else:
            assert (a / name).read_bytes() == (b / name).read_bytes(), name
    got = read_outputs(b, Topics(friction_wrench='/friction_wrench/finger_'))
    assert len(got['normal_forces']) == k


def test_pair_chunk_equals_pair_events():
    rng = np.random.default_rng(11)
    for _ in range(200):
        n = int(rng.integers(1, 40))
        is_c = rng.random(n) < rng.random()
        stamps = rng.integers(0, 5, size=n) * 10 - rng.integers(0, 2, size=n) * 7
        stamps[rng.random(n) < 0.2] = 0
        tol = int(rng.integers(0, 25))
        kinds = [pipeline.CONTACTS if c else pipeline.EXTERNAL_WRENCH for c in is_c]
        want = pipeline.pair_events(zip(kinds, stamps.tolist()), tol)
        cut = int(rng.integers(0, n + 1))     # as two chunks, the state carried over
        last = {}
        for part in (slice(0, cut), slice(cut, n)):
            ci, wi, answered, waiting, stamp = replay_module.pair_chunk(
                is_c[part], stamps[part], tol, last.get(True), last.get(False))
            off = part.start
            for k in range(len(ci)):
                p = want[off + k]
                assert answered[k] == (p.outcome == pipeline.ANSWERED)
                assert waiting[k] == (p.outcome == pipeline.WAITING)
                for got, ref in ((ci[k], p.contacts_index), (wi[k], p.wrench_index)):
                    assert (got == -2) == (ref is None)
                    assert got < 0 or got + off == ref
                    assert got != -1 or ref < off
                if not waiting[k]:
                    assert stamp[k] == p.stamp_ns
            for c in (True, False):
                sel = np.flatnonzero(is_c[part] == c)
                if len(sel):
                    last[c] = int(stamps[part][sel[-1]])


def random_items(seed, contacts_type='pose_array', n=160):
    """
    Return a random stream of every kind of message and event the pipeline knows.

    Repeated, moved, collinear, singular and static (stamp 0) contacts; NaN, stale,
    other-frame and badly stamped wrenches; other frames for contacts; messages in
    big-endian CDR or with trailing bytes (not the replay's fixed layout); loads
    beyond the force limit. Each is a raw CDR message, in arrival order.
    """
    rng = np.random.default_rng(seed)
    sc = generate(duration=0.4, rate=100.0, contacts_rate=25.0, seed=seed, tilt_deg=20.0,
                  shake_accel=3.0)
    make = point_cloud if contacts_type == 'point_cloud2' else pose_array
    msgtype = CLOUD if contacts_type == 'point_cloud2' else POSE_ARRAY
    line = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]])
    geometries = [(sc.points, sc.normals), (sc.points * 1.01, sc.normals),
                  (line, sc.normals), singular_geometry()]
    stamp = 1_000_000_000
    items, g, t, n_contacts = [], 0, 0, 0
    for k in range(n):
        t += int(rng.integers(1, 3_000_000))
        stamp += int(rng.integers(0, 20_000_000))
        r = rng.random()
        frame = 'object' if rng.random() > 0.04 else 'tool0'
        little = rng.random() > 0.05
        if r < 0.25:
            if rng.random() < 0.3:
                g = int(rng.choice(4, p=[0.4, 0.3, 0.15, 0.15]))
            n_contacts += 1
            g = {10: 3, 13: 0}.get(n_contacts, g)     # contacts 10 to 12 are singular
            s = 0 if rng.random() < 0.05 else stamp - int(rng.integers(0, 10_000_000))
            msg = make(*geometries[g], s, frame)
            if rng.random() < 0.03:
                msg.header.stamp.nanosec = 1_500_000_000
            raw = bytes(TS.serialize_cdr(msg, msgtype, little_endian=little))
            items.append(('/contacts', msgtype, t, raw))
        else:
            load = sc.wrenches[k % len(sc.wrenches)].copy()
            x = rng.random()
            if x < 0.03:
                load[1] = float('nan')
            elif x < 0.06:
                load *= 60.0                     # beyond max_normal_force
            elif x < 0.08:
                load[2] = -1e200                 # finite, beyond the solver's LOAD_MAX
            s = stamp - int(rng.integers(0, 10_000_000 if rng.random() > 0.05 else 90_000_000))
            msg = wrench(load, s, frame)
            if rng.random() < 0.02:
                msg.header.stamp.nanosec = 2_000_000_000
            raw = bytes(TS.serialize_cdr(msg, WRENCH, little_endian=little))
            if rng.random() < 0.03:
                raw += b'\0\0'                   # what rosbags accepts, the replay does not
            items.append(('/external_wrench', WRENCH, t, raw))
    return items


@pytest.mark.parametrize('seed,contacts_type', [(1, 'pose_array'), (2, 'pose_array'),
                                                (3, 'point_cloud2')])
def test_fast_path_equals_the_pipeline_alone(tmp_path, seed, contacts_type):
    """
    The replay's fast path gives what feeding every message to the pipeline gives.

    ``batch=False`` is the node's own logic (test_replay_equals_live_node_* check it
    against the live node); infeasible pairs publish ``max_force``, which is unique.
    """
    items = random_items(seed, contacts_type)
    bag = write_messages(tmp_path / 'in', items)
    settings = cli_settings(['--on-infeasible', 'max_force', '--contacts-type', contacts_type,
                             '--stamp-tolerance', '0.03'])
    ref = replay(bag, tmp_path / 'ref', settings=settings, batch=False)
    want = read_outputs(tmp_path / 'ref')
    c = ref.counters
    assert min(c['answered'], c['stale'], c['invalid'], c['frame_mismatch'],
               c['singular'], c['infeasible_solves']) >= 1, c
    for chunk in (5, 8192):
        s = replay(bag, tmp_path / f'fast{chunk}', settings=settings, chunk=chunk)
        got = read_outputs(tmp_path / f'fast{chunk}')
        assert s.counters == c
        assert s.batched > s.single
        for key in ('time_ns', 'friction_stamp_ns'):
            assert got[key].tolist() == want[key].tolist()
        for key in ('normal_forces', 'friction_wrenches'):
            np.testing.assert_allclose(got[key], want[key], rtol=0, atol=1e-9)
        assert got['frame_id'] == want['frame_id']


def test_best_effort_answers_equal_the_pipeline_alone(tmp_path):
    """
    Infeasible pairs (best effort, solved one by one) amid batched ones: as the pipeline.

    The demo's motion at 1 kHz where the shake first needs more than mu 0.5; the best
    effort is not unique, so the pipeline's solve must start where the node's would.
    """
    from dataclasses import replace as dc_replace
    sc = generate(duration=1.5, rate=1000.0, contacts_rate=100.0, tilt_deg=50.0,
                  shake_accel=8.0)
    lo, hi = sc.stamps_ns[0] + 620_000_000, sc.stamps_ns[0] + 675_000_000
    keep = (sc.stamps_ns >= lo) & (sc.stamps_ns < hi)
    cs = sc.contacts_stamps_ns
    window = dc_replace(sc, stamps_ns=sc.stamps_ns[keep], wrenches=sc.wrenches[keep],
                        tilt=sc.tilt[keep], contacts_stamps_ns=cs[(cs >= lo) & (cs < hi)])
    write_bag(window, tmp_path / 'in')
    ref = replay(tmp_path / 'in', tmp_path / 'ref', batch=False)
    s = replay(tmp_path / 'in', tmp_path / 'out', chunk=40)
    assert s.counters == ref.counters
    assert ref.infeasible >= 10 and s.batched >= 10 and s.single == ref.infeasible
    a, b = read_outputs(tmp_path / 'ref'), read_outputs(tmp_path / 'out')
    np.testing.assert_allclose(b['normal_forces'], a['normal_forces'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b['friction_wrenches'], a['friction_wrenches'], rtol=0,
                               atol=1e-9)


def test_max_objective_answers_equal_the_pipeline_alone(tmp_path):
    """
    ``objective: max`` replays as the node answers (a review's find).

    The batch's ``'max'`` members whose second stage (least total among the least largest)
    it does not settle are solved one by one; the replay had taken their first-stage
    points, up to 0.33 N from the node's answer with the same largest force.
    """
    sc = generate(duration=1.0, rate=200.0, contacts_rate=25.0, seed=3, tilt_deg=20.0,
                  shake_accel=3.0)
    write_bag(sc, tmp_path / 'in')
    settings = pipeline.Settings.from_mapping({'objective': 'max'})
    ref = replay(tmp_path / 'in', tmp_path / 'ref', settings=settings, batch=False)
    s = replay(tmp_path / 'in', tmp_path / 'out', settings=settings)
    assert s.counters == ref.counters and ref.counters['answered'] > 200
    a, b = read_outputs(tmp_path / 'ref'), read_outputs(tmp_path / 'out')
    np.testing.assert_allclose(b['normal_forces'], a['normal_forces'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b['friction_wrenches'], a['friction_wrenches'], rtol=0,
                               atol=1e-9)
