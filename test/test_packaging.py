"""Build the package with colcon and check the install layout that `ros2 run` relies on."""

import os
from pathlib import Path
import shutil
import subprocess
import sys

from ament_index_python.packages import get_package_prefix
from ament_index_python.packages import get_package_share_directory
import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = 'grasp_friction_node'
# Never copied into the scratch workspace: venvs, VCS data, colcon and pytest output.
NOT_SOURCES = {
    '.git', '.venv', 'build', 'install', 'log', '.hypothesis', '.pytest_cache', 'out',
}


def _ignore(directory, names):
    top = Path(directory) == ROOT
    return [n for n in names
            if (top and n in NOT_SOURCES) or n == '__pycache__' or n.endswith('.egg-info')]


@pytest.fixture(scope='module')
def install_base(tmp_path_factory):
    """Copy the sources into a scratch workspace, `colcon build` there; return install/."""
    ws = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(ROOT, ws / 'src' / PKG, ignore=_ignore)
    colcon = Path(sys.executable).parent / 'colcon'
    assert colcon.exists(), 'colcon is not installed next to %s' % sys.executable
    env = dict(os.environ, COLCON_HOME=str(ws / 'colcon_home'))
    proc = subprocess.run(
        [str(colcon), '--log-base', str(ws / 'log'), 'build',
         '--base-paths', str(ws / 'src'),
         '--build-base', str(ws / 'build'),
         '--install-base', str(ws / 'install'),
         '--event-handlers', 'console_direct+'],
        cwd=ws, env=env, stdin=subprocess.DEVNULL,
        capture_output=True, text=True, timeout=600)
    # stderr holds a harmless "byte-compiling is disabled" note; show it only on failure.
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws / 'install'


def test_ament_index_marker(install_base):
    marker = install_base / PKG / 'share' / 'ament_index' / 'resource_index' / 'packages' / PKG
    assert marker.is_file()


@pytest.mark.parametrize('relative', ['package.xml', 'config/params.yaml'])
def test_share_files(install_base, relative):
    assert (install_base / PKG / 'share' / PKG / relative).is_file()


@pytest.mark.parametrize('exe', ['grasp_friction_node', 'grasp-friction'])
def test_executables_where_ros2_run_looks(install_base, exe):
    path = install_base / PKG / 'lib' / PKG / exe
    assert path.is_file() and os.access(path, os.X_OK)
    shebang = path.read_text().splitlines()[0]
    assert shebang.startswith('#!') and 'python' in shebang


def test_ament_index_resolves_the_prefix(install_base, monkeypatch):
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(install_base / PKG))
    prefix = Path(get_package_prefix(PKG))
    assert prefix == install_base / PKG
    assert (prefix / 'lib' / PKG / PKG).is_file()
    share = Path(get_package_share_directory(PKG))
    assert share == install_base / PKG / 'share' / PKG


def test_installed_library_is_importable(install_base):
    site = sorted((install_base / PKG / 'lib').glob('python3*/site-packages'))
    assert site, 'no site-packages under %s' % (install_base / PKG / 'lib')
    env = dict(os.environ, PYTHONPATH=str(site[0]))
    proc = subprocess.run(
        [sys.executable, '-c', 'import %s; print(%s.__file__)' % (PKG, PKG)],
        cwd=install_base, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert Path(proc.stdout.strip()).is_relative_to(site[0])
