"""
The demo end to end: the node as a process, the generated recording played into it live.

A short, slow recording (3 s at 10 Hz) keeps this to about ten seconds and lets the node
keep up even on a loaded machine. The node's live outputs, as
recorded, must equal the offline replay of the same input, and the node's own counters
(its last /diagnostics) must account for every message played.
"""

import os
from pathlib import Path
import subprocess
import sys

from grasp_friction_node import demo, Grasp
from grasp_friction_node import messages as gm
from grasp_friction_node.replay import read_outputs, replay
from grasp_friction_node.scenario import generate, quaternion_from_z_axis
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

ROOT = Path(__file__).resolve().parents[1]
TS = get_typestore(Stores.ROS2_JAZZY)
#: This module's ROS domain (201..231, offset from test_replay's in the same process).
DOMAIN = 201 + (os.getpid() + 15) % 31
#: A short, slow recording: the node keeps up even on a loaded 2-core machine.
DURATION, RATE = 3.0, 10.0


def pose_array(points, normals):
    """Return a rosbags PoseArray carrying the contacts (normals as pose z axes)."""
    t = TS.types
    types = gm.MessageTypes.from_typestore(TS)
    poses = [t['geometry_msgs/msg/Pose'](
        position=t['geometry_msgs/msg/Point'](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=t['geometry_msgs/msg/Quaternion'](
            x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))
        for p, q in zip(points, quaternion_from_z_axis(normals))]
    return t['geometry_msgs/msg/PoseArray'](header=gm.build_header(types, 1, 'object'),
                                            poses=poses)


def test_demo_end_to_end(tmp_path):
    out = tmp_path / 'demo_output'
    out.mkdir()
    (out / demo.MARKER).write_text('previous run\n')
    (out / 'stale.txt').write_text('from a previous run')
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run(
        [sys.executable, '-m', 'grasp_friction_node.cli', 'demo', '-o', str(out),
         '--duration', str(DURATION), '--rate', str(RATE), '--contacts-rate', str(RATE)],
        capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    text = proc.stdout
    assert f'outputs in {out.resolve()}/' in text
    # The previous demo's outputs were replaced, nothing else was left beside them.
    assert not (out / 'stale.txt').exists()
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [demo.MARKER, 'input_bag', 'output_bag', 'plot.png', 'table.csv', 'node.log'])
    assert [p.name for p in tmp_path.iterdir()] == ['demo_output']

    live = read_outputs(out / 'output_bag')
    offline = replay(out / 'input_bag', tmp_path / 'again')
    again = read_outputs(tmp_path / 'again')
    sc = generate(duration=DURATION, rate=RATE, contacts_rate=RATE)
    assert offline.messages == len(sc.stamps_ns) + len(sc.contacts_stamps_ns)
    n = len(live['normal_forces'])
    assert offline.pairs == n > 0
    assert live['friction_stamp_ns'].tolist() == again['friction_stamp_ns'].tolist()
    # Row by row the live answers equal the replay's, but where the node took a contacts
    # message before a wrench published just before it (two topics have no common order).
    same = np.abs(live['normal_forces'] - again['normal_forces']).max(axis=1) <= 1e-9
    assert same.mean() >= 0.9
    printed = next(line for line in text.splitlines() if line.startswith('  check'))
    assert printed == '  check       ' + demo.compare_line(live, again), text
    assert f'all {n} live answers equal' in printed or f' of {n} live answers equal' in printed
    # Every live answer, in order or not, is the solve of the fixed contacts with one of
    # the wrenches stamped within the stamp tolerance before its stamp (to 1e-6 N: this
    # reference is the batched solve, whose best effort for an infeasible pair may differ
    # from the node's single-grasp one; those pairs are compared where they are optimal).
    c = gm.contacts_from_pose_array(pose_array(sc.points, sc.normals))
    n_wrench = len(sc.stamps_ns)
    grasp = Grasp(np.broadcast_to(c.points, (n_wrench, 3, 3)),
                  np.broadcast_to(c.normals, (n_wrench, 3, 3)))
    solves = grasp.min_normal_forces(sc.wrenches, 0.5, max_force=100.0)
    feasible = solves.status == 'optimal'
    for k in range(n):
        stamp = live['friction_stamp_ns'][k]
        near = (sc.stamps_ns <= stamp) & (sc.stamps_ns >= stamp - 50_000_000)
        if not feasible[near].all():
            continue
        err = np.abs(solves.normal_forces[near] - live['normal_forces'][k]).max(axis=1)
        ferr = np.abs(solves.friction_wrenches[near] - live['friction_wrenches'][k])
        assert min(np.maximum(err, ferr.reshape(len(err), -1).max(axis=1))) <= 1e-6
    with Reader(out / 'output_bag') as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
        raws = [(c.topic, 0, bytes(raw)) for c, _, raw in reader.messages()]
    assert topics['/markers'] >= 1 and topics['/diagnostics'] >= 1
    diag = demo._last_diagnostics(raws)
    assert int(diag['received_contacts']) == len(sc.contacts_stamps_ns)
    assert int(diag['received_wrench']) == len(sc.stamps_ns)
    assert int(diag['answered']) == offline.pairs
    assert (out / 'plot.png').read_bytes()[:4] == b'\x89PNG'
    assert 'listening on' in (out / 'node.log').read_text()


def test_demo_refuses_a_directory_it_did_not_write(tmp_path):
    mine = tmp_path / 'results'
    mine.mkdir()
    (mine / 'thesis.tex').write_text('precious')
    with pytest.raises(demo.DemoError, match='is not a previous demo output'):
        demo.run_demo(mine)
    assert (mine / 'thesis.tex').read_text() == 'precious'
    assert [p.name for p in tmp_path.iterdir()] == ['results']


def test_demo_script_runs_setup_then_the_demo():
    text = (ROOT / 'scripts' / 'demo.sh').read_text()
    assert 'scripts/setup_venv.sh' in text and 'grasp_friction_node.cli demo' in text
    assert os.access(ROOT / 'scripts' / 'demo.sh', os.X_OK)
