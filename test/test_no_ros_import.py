"""The library core must import without ROS, rosbags, matplotlib or yaml."""

import json
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = (
    'rclpy', 'rosidl', 'rcl', 'geometry_msgs', 'sensor_msgs', 'std_msgs',
    'visualization_msgs', 'diagnostic_msgs', 'builtin_interfaces', 'rosbags',
    'matplotlib', 'yaml',
)
# The modules that may import ROS and the tools' dependencies (docs/design.md).
ROS_MODULES = ('node', 'cli', 'replay', '__main__')

PROBE = """
import importlib, json, pkgutil, sys
startup = sorted(sys.modules)
loaded = {}

def load(name):
    before = set(sys.modules)
    module = importlib.import_module(name)
    loaded[name] = sorted(set(sys.modules) - before)
    return module

names = sys.argv[1:]
if names == ['--submodules']:
    pkg = load('grasp_friction_node')
    names = sorted(m.name for m in pkgutil.iter_modules(pkg.__path__, pkg.__name__ + '.')
                   if m.name.rsplit('.', 1)[1] not in %r)
for name in names:
    load(name)
print(json.dumps({'startup': startup, 'loaded': loaded}))
""" % (ROS_MODULES,)


def _probe(*names):
    """Import `names` in a fresh interpreter in the repo root; map each to what it loaded."""
    proc = subprocess.run(
        [sys.executable, '-c', PROBE, *names], cwd=ROOT,
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert _forbidden(report['startup']) == [], 'the interpreter itself loaded ROS modules'
    return {name: _forbidden(mods) for name, mods in report['loaded'].items()}


def _forbidden(modules):
    return sorted(m for m in modules if m.split('.')[0].startswith(FORBIDDEN))


def test_import_package_loads_no_ros_module():
    assert _probe('grasp_friction_node') == {'grasp_friction_node': []}


def test_core_submodules_load_no_ros_module():
    offenders = _probe('--submodules')
    pkg_dir = ROOT / 'grasp_friction_node'
    on_disk = {f.stem for f in pkg_dir.glob('*.py')}
    on_disk |= {f.parent.name for f in pkg_dir.glob('*/__init__.py')}
    expected = {'grasp_friction_node.' + n for n in on_disk - {'__init__', *ROS_MODULES}}
    assert expected <= set(offenders), 'pkgutil missed some submodules'
    assert {name: mods for name, mods in offenders.items() if mods} == {}
