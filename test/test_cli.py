"""
The ``grasp-friction`` command line: ``solve`` on the paper's examples, errors, usage.

Every number printed is checked against a direct call of the library.
"""

import json
import math
from pathlib import Path
import subprocess
import sys

from grasp_friction_node import cli, Grasp
import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / 'examples'
R2, R3 = math.sqrt(2), math.sqrt(3)


def library(path):
    """Solve an example file with the library directly."""
    d = yaml.safe_load(Path(path).read_text())
    grasp = Grasp(d['points'], d['normals'])
    return grasp, grasp.min_normal_forces(
        d['load'], d['mu'], safety_factor=d.get('safety_factor', 1.0),
        min_force=d.get('min_force', 0.0), max_force=d.get('max_force', math.inf))


def run(argv, capsys):
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def table_rows(text):
    """Return ``{finger: [N, |F|, fx, fy, fz, slip margin, use]}`` parsed from the table."""
    rows = {}
    for line in text.splitlines():
        parts = line.replace('(', ' ').replace(')', ' ').replace(',', ' ').split()
        if len(parts) == 8 and parts[0] in ('1', '2', '3'):
            rows[int(parts[0])] = [float(v) for v in parts[1:]]
    return rows


def test_example_files_hold_the_papers_grasps():
    e1 = yaml.safe_load((EXAMPLES / 'paper_example1.yaml').read_text())
    assert e1['points'] == [[0, 2, 5], [2, 0, 4], [2, 2, 0]]
    assert e1['normals'] == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    # The exact load 10 (-1/sqrt2, 0, -1/sqrt2; 0, 3/sqrt2, 0), to the last bit.
    assert e1['load'] == [-5 * R2, 0.0, -5 * R2, 0.0, 15 * R2, 0.0]
    e2 = yaml.safe_load((EXAMPLES / 'paper_example2.yaml').read_text())
    assert np.array_equal(e2['points'], [[1, 0, 0], [-0.5, R3 / 2, 0], [-0.5, -R3 / 2, 0]])
    assert np.array_equal(e2['normals'], -np.array(e2['points']))
    assert e2['load'] == [0, 0, -10, 0, 0, 0]


@pytest.mark.parametrize('name', ['paper_example1.yaml', 'paper_example2.yaml'])
def test_solve_table_matches_the_library(name, capsys):
    path = EXAMPLES / name
    _, want = library(path)
    rc, out, err = run(['solve', str(path)], capsys)
    assert rc == 0 and err == ''
    rows = table_rows(out)
    assert sorted(rows) == [1, 2, 3]
    for i in range(3):
        n, f, fx, fy, fz, slip, use = rows[i + 1]
        fw = want.friction_wrenches[i]
        assert n == pytest.approx(want.normal_forces[i], abs=6e-5)
        assert f == pytest.approx(np.linalg.norm(fw[:3]), abs=6e-5)
        assert [fx, fy, fz] == pytest.approx(fw[:3], abs=6e-5)
        assert slip == pytest.approx(want.slip_margin[i], abs=6e-5)
        assert use == pytest.approx(want.friction_use[i], abs=6e-5)
    assert f'required mu         {want.required_mu:.4f}' in out
    assert 'status              optimal' in out
    assert 'Paper, Example' in out


@pytest.mark.parametrize('name', ['paper_example1.yaml', 'paper_example2.yaml'])
def test_solve_json_matches_the_library(name, capsys):
    path = EXAMPLES / name
    grasp, want = library(path)
    rc, out, _ = run(['solve', str(path), '--json'], capsys)
    assert rc == 0
    got = json.loads(out)
    assert got['status'] == str(want.status) == 'optimal'
    assert got['required_mu'] == pytest.approx(float(want.required_mu), rel=1e-12)
    assert got['best_effort'] is False
    for i, finger in enumerate(got['fingers']):
        assert finger['finger'] == i + 1
        assert finger['normal_force'] == pytest.approx(want.normal_forces[i], abs=1e-12)
        np.testing.assert_allclose(finger['friction_wrench'], want.friction_wrenches[i],
                                   atol=1e-12)
        assert finger['slip_margin'] == pytest.approx(want.slip_margin[i], abs=1e-12)
        np.testing.assert_allclose(finger['normal'], grasp.normals[i], atol=0)
    # The friction wrenches close the balance of eq. (2): load + sum N nu + sum F = 0.
    nu = grasp.nu
    total = np.array(got['load']) + sum(f['normal_force'] * nu[i] + np.array(f['friction_wrench'])
                                        for i, f in enumerate(got['fingers']))
    np.testing.assert_allclose(total, 0, atol=1e-9)


def test_flags_alone_and_flags_over_the_file(capsys):
    rc, out, _ = run(['solve', '--json', f'--points=1,0,0; -0.5,{R3 / 2!r},0; '
                      f'-0.5,{-R3 / 2!r},0', f'--normals=-1,0,0;0.5,{-R3 / 2!r},0;'
                      f'0.5,{R3 / 2!r},0', '--load', '0,0,-10,0,0,0', '--mu', '0.5',
                      '--max-force', '100'], capsys)
    assert rc == 0
    by_flags = json.loads(out)
    rc, out, _ = run(['solve', '--json', str(EXAMPLES / 'paper_example2.yaml')], capsys)
    from_file = json.loads(out)
    for a, b in zip(by_flags['fingers'], from_file['fingers']):
        assert a['normal_force'] == pytest.approx(b['normal_force'], abs=1e-12)
    # A larger mu over the file's needs less grip.
    rc, out, _ = run(['solve', '--json', str(EXAMPLES / 'paper_example2.yaml'), '--mu', '1.0'],
                     capsys)
    looser = json.loads(out)
    assert looser['total_normal_force'] < from_file['total_normal_force'] - 1e-6
    assert looser['fingers'][0]['mu'] == 1.0


def test_infeasible_exits_3_with_the_best_effort_shown(capsys):
    _, want = library(EXAMPLES / 'paper_example2.yaml')
    rc, out, _ = run(['solve', str(EXAMPLES / 'paper_example2.yaml'), '--max-force',
                      str(0.5 * float(np.sum(want.normal_forces)) / 3)], capsys)
    assert rc == 3
    assert 'status              infeasible' in out


def run_error(argv, capsys):
    rc, out, err = run(argv, capsys)
    lines = err.strip().splitlines()
    assert rc == 1 and len(lines) == 1, err
    assert lines[0].startswith('grasp-friction solve: error: ') and 'Traceback' not in err
    return lines[0]


def test_solve_errors_are_one_line(tmp_path, capsys):
    assert 'cannot read' in run_error(['solve', str(tmp_path / 'none.yaml')], capsys)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('points: [1, 2\n')
    assert 'not valid YAML' in run_error(['solve', str(bad)], capsys)
    bad.write_text('points: [[0, 0, 0], [1, 0, 0], [0, 1, 0]]\nnormals: [[0, 0, 1]]\n')
    assert "'normals' must have shape (3, 3), got (1, 3)" in run_error(['solve', str(bad)],
                                                                       capsys)
    bad.write_text('pointz: 1\n')
    assert 'unknown key(s) pointz' in run_error(['solve', str(bad)], capsys)
    d = yaml.safe_load((EXAMPLES / 'paper_example2.yaml').read_text())
    del d['load']
    bad.write_text(yaml.safe_dump(d))
    assert "missing 'load'" in run_error(['solve', str(bad)], capsys)
    bad.write_bytes(b'\xffpoints: 1\n')
    assert 'is not UTF-8 text' in run_error(['solve', str(bad)], capsys)
    # integers beyond float64 (YAML reads them exactly): one line each, not an OverflowError
    for key, value in (('mu', 10 ** 400), ('points', [[10 ** 400, 0, 0], [1, 0, 0], [0, 1, 0]]),
                       ('max_force', 10 ** 400)):
        d = yaml.safe_load((EXAMPLES / 'paper_example2.yaml').read_text())
        d[key] = value
        bad.write_text(yaml.safe_dump(d))
        assert repr(key) in run_error(['solve', str(bad)], capsys)


def test_singular_and_degenerate_grasps_are_reported(tmp_path, capsys):
    d = yaml.safe_load((EXAMPLES / 'paper_example2.yaml').read_text())
    q = np.array([0.0, -2.0, 0.0])   # every tangent line passes through q: singular
    p = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0]])
    dq = q - p
    d['points'] = p.tolist()
    d['normals'] = np.stack([-dq[:, 1], dq[:, 0], np.zeros(3)], axis=1).tolist()
    bad = tmp_path / 'singular.yaml'
    bad.write_text(yaml.safe_dump(d))
    assert "Theorem 1's condition fails" in run_error(['solve', str(bad)], capsys)
    d['points'] = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
    bad.write_text(yaml.safe_dump(d))
    assert 'collinear' in run_error(['solve', str(bad)], capsys)


def test_usage_errors_exit_2(capsys):
    assert cli.main([]) == 2
    assert cli.main(['frobnicate']) == 2
    assert cli.main(['solve', '--load', '1,2']) == 2
    err = capsys.readouterr().err
    assert 'expected 6 comma-separated numbers' in err
    assert cli.main(['--help']) == 0


def test_console_script_module_entry():
    """``python -m grasp_friction_node.cli`` runs main() and returns its exit code."""
    proc = subprocess.run([sys.executable, '-m', 'grasp_friction_node.cli', 'solve',
                           str(EXAMPLES / 'paper_example1.yaml'), '--json'],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['status'] == 'optimal'
