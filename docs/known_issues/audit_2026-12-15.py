"""
Re-run the open cases of the accuracy audit of 2026-12-15 (docs/grip.md, "Known issues").

Usage: ``.venv/bin/python docs/known_issues/audit_2026-12-15.py``. Prints, per case, our
status, forces, total, worst friction use and cone slack (newtons); the cases' inputs are
in ``audit_2026-12-15.json`` next to this file (floats written by ``json``: exact).
Reference solutions need the test extras (CVXPY + Clarabel): see
``test/test_grip_oracle.py``.
"""

import json
import os

from grasp_friction_node import Grasp, GraspError, min_normal_forces
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def _arr(x):
    return np.array(x, float) if isinstance(x, list) else x


def main():
    cases = json.load(open(os.path.join(HERE, 'audit_2026-12-15.json')))
    for name, d in cases.items():
        if name.startswith('K_'):           # a batch of two members
            r = min_normal_forces(Grasp(np.array(d['P']), np.array(d['n'])),
                                  np.array(d['load']), np.array(d['mu']),
                                  safety_factor=d['s'], min_force=np.array(d['lo']),
                                  max_force=np.array(d['hi']))
            k = np.array(d['mu'][1]) / d['s']
            f = np.linalg.norm(r.friction_wrenches[1][:, :3], axis=1)
            print(f'{name}: member 1 {r.status[1]}, cone slack [N] '
                  f'{(k * r.normal_forces[1] - f).tolist()}')
            continue
        try:
            r = min_normal_forces(Grasp(np.array(d['P']), np.array(d['n'])),
                                  np.array(d['load']), _arr(d['mu']), safety_factor=d['s'],
                                  min_force=_arr(d['lo']), max_force=_arr(d['hi']),
                                  objective=d['objective'])
        except GraspError as exc:
            print(f'{name}: GraspError: {exc}')
            continue
        N = r.normal_forces
        k = np.broadcast_to(_arr(d['mu']), (3,)) / d['s']
        slack = k * N - np.linalg.norm(r.friction_wrenches[:, :3], axis=1)
        print(f'{name} ({d["objective"]}): {r.status}, N {N.tolist()}, total {N.sum():.10g}, '
              f'worst use {np.max(r.friction_use):.10g}, cone slack [N] {slack.tolist()}')


if __name__ == '__main__':
    main()
