"""
Every numeric argument of the public API, poisoned one component at a time.

A NaN or an infinity in any component, passed as a list, a float64 array, a float32
array or a non-contiguous array, must raise ``GraspError`` naming the argument: the
fast paths for plain float arrays check their inputs their own way (one had let a NaN
through anywhere but in the first component of a load, and returned NaN forces).
"""

import itertools
import math

from grasp_friction_node import decompose, Grasp, GraspError, min_normal_forces
import numpy as np
import pytest

ANGLES = np.radians([0.0, 120.0, 240.0])
POINTS = 0.05 * np.stack([np.cos(ANGLES), np.sin(ANGLES), 0.0 * ANGLES], axis=1)
NORMALS = -POINTS
WRENCH = np.array([0.0, 0.0, -10.0, 0.01, 0.0, 0.0])
BAD = [math.nan, math.inf, -math.inf]


def containers(x):
    """``x`` as each kind of container a caller may pass."""
    x = np.asarray(x, dtype=float)
    strided = np.repeat(x, 2, axis=-1)[..., ::2]        # the same values, not contiguous
    assert not strided.flags.c_contiguous
    return [x.tolist(), x, x.astype(np.float32), strided]


def poisoned(x, bad):
    """Yield copies of ``x`` with one component set to ``bad``, in every container."""
    for idx in itertools.product(*map(range, np.shape(x))):
        y = np.array(x, dtype=float)
        y[idx] = bad
        yield from containers(y)


@pytest.mark.parametrize('bad', BAD)
@pytest.mark.parametrize('which', ['points', 'normals'])
def test_a_bad_contact(which, bad):
    for v in poisoned(POINTS if which == 'points' else NORMALS, bad):
        args = (v, NORMALS) if which == 'points' else (POINTS, v)
        with pytest.raises(GraspError, match=f'`{which}`'):
            Grasp(*args)
        with pytest.raises(GraspError, match=f'`{which}`'):
            decompose(*args, WRENCH)


@pytest.mark.parametrize('bad', BAD)
def test_a_bad_wrench_or_load(bad):
    g = Grasp(POINTS, NORMALS)
    for v in poisoned(WRENCH, bad):
        for fn in (lambda: decompose(POINTS, NORMALS, v), lambda: g.decompose(v)):
            with pytest.raises(GraspError, match='`wrench` must be finite'):
                fn()
        for fn in (lambda: g.friction_wrenches(v, [1.0, 1.0, 1.0]),
                   lambda: g.friction_affine(v), lambda: g.min_normal_forces(v, 0.5),
                   lambda: g.min_normal_forces(v, 0.5, max_force=20.0, objective='max')):
            with pytest.raises(GraspError, match='`load` must be finite'):
                fn()


# (an infinite max_force is no limit: valid)
ARGUMENTS = ('mu', 'min_force', 'max_force', 'safety_factor')
CASES = [(n, b) for n in ARGUMENTS for b in BAD if not (n == 'max_force' and b == math.inf)]


@pytest.mark.parametrize('name, bad', CASES)
def test_a_bad_solver_argument(name, bad):
    g = Grasp(POINTS, NORMALS)
    base = {'mu': 0.5, 'min_force': 0.0, 'max_force': 100.0, 'safety_factor': 1.0}
    values = [bad, np.float64(bad)]
    if name != 'safety_factor':
        values += list(poisoned(np.full(3, base[name]), bad))
    for v in values:
        kw = dict(base, **{name: v})
        with pytest.raises(GraspError, match=f'`{name}`'):
            min_normal_forces(g, WRENCH, kw.pop('mu'), **kw)


@pytest.mark.parametrize('bad', BAD)
def test_bad_normal_forces(bad):
    g = Grasp(POINTS, NORMALS)
    for v in poisoned(np.ones(3), bad):
        with pytest.raises(GraspError, match='`normal_forces`'):
            g.friction_wrenches(WRENCH, v)


def test_integers_beyond_float64():
    # (a bare OverflowError had come out of every conversion: no argument named)
    big = 10 ** 400
    g = Grasp(POINTS, NORMALS)
    wrench = [big, 0, 0, 0, 0, 0]
    cases = [('points', lambda: Grasp([[big, 0, 0], [0, 1, 0], [0, 0, 1]], NORMALS)),
             ('normals', lambda: decompose(POINTS, [[big, 0, 0], [0, 1, 0], [0, 0, 1]],
                                           WRENCH)),
             ('wrench', lambda: decompose(POINTS, NORMALS, wrench)),
             ('wrench', lambda: g.decompose(wrench)),
             ('load', lambda: g.friction_wrenches(wrench, [1.0, 1.0, 1.0])),
             ('normal_forces', lambda: g.friction_wrenches(WRENCH, [big, 1, 1])),
             ('load', lambda: min_normal_forces(g, wrench, 0.5)),
             ('mu', lambda: min_normal_forces(g, WRENCH, big)),
             ('mu', lambda: min_normal_forces(g, WRENCH, [0.5, big, 0.5])),
             ('safety_factor', lambda: min_normal_forces(g, WRENCH, 0.5, safety_factor=big)),
             ('min_force', lambda: min_normal_forces(g, WRENCH, 0.5, min_force=big)),
             ('max_force', lambda: min_normal_forces(g, WRENCH, 0.5, max_force=big))]
    for name, fn in cases:
        with pytest.raises(GraspError, match=f'`{name}`') as info:
            fn()
        assert len(str(info.value)) < 200        # the huge value abbreviated
