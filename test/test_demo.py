"""
The demo end to end: the node as a process, the generated recording played into it live.

A short (2 s) recording keeps this to about ten seconds. The node's live outputs, as
recorded, must equal the offline replay of the same input, and the node's own counters
(its last /diagnostics) must account for every message played.
"""

import os
from pathlib import Path
import subprocess
import sys

from grasp_friction_node import demo
from grasp_friction_node.replay import read_outputs, replay
from grasp_friction_node.scenario import generate
import numpy as np
import pytest
from rosbags.rosbag2 import Reader

ROOT = Path(__file__).resolve().parents[1]
#: This module's ROS domain (201..231, offset from test_replay's in the same process).
DOMAIN = 201 + (os.getpid() + 15) % 31


def test_demo_end_to_end(tmp_path):
    out = tmp_path / 'demo_output'
    out.mkdir()
    (out / demo.MARKER).write_text('previous run\n')
    (out / 'stale.txt').write_text('from a previous run')
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run(
        [sys.executable, '-m', 'grasp_friction_node.cli', 'demo', '-o', str(out),
         '--duration', '2'], capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    text = proc.stdout
    assert f'outputs in {out.resolve()}/' in text
    assert 'check       live outputs = offline replay' in text
    # The previous demo's outputs were replaced, nothing else was left beside them.
    assert not (out / 'stale.txt').exists()
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [demo.MARKER, 'input_bag', 'output_bag', 'plot.png', 'table.csv', 'node.log'])
    assert [p.name for p in tmp_path.iterdir()] == ['demo_output']

    live = read_outputs(out / 'output_bag')
    offline = replay(out / 'input_bag', tmp_path / 'again')
    again = read_outputs(tmp_path / 'again')
    sc = generate(duration=2.0)
    assert offline.messages == len(sc.stamps_ns) + len(sc.contacts_stamps_ns)
    assert offline.pairs == len(live['normal_forces']) > 0
    np.testing.assert_allclose(live['normal_forces'], again['normal_forces'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(live['friction_wrenches'], again['friction_wrenches'], rtol=0,
                               atol=1e-9)
    assert live['friction_stamp_ns'].tolist() == again['friction_stamp_ns'].tolist()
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
