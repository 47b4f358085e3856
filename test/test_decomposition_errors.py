"""Tier 3: every failure mode raises a clear error naming what was wrong."""

from grasp_friction_node import Grasp, GraspError, SingularGraspError, SINGULARITY_TOLERANCE
import numpy as np
import pytest

P = np.array([[1.0, 0, 0], [-0.5, 0.8, 0.1], [-0.5, -0.8, -0.1]])
N = -P


@pytest.mark.parametrize('points, normals, match', [
    (np.zeros((4, 3)), N, r'`points` to have shape \(\.\.\., 3, 3\), got \(4, 3\)'),
    (P, np.zeros(3), r'`normals` to have shape \(\.\.\., 3, 3\), got \(3,\)'),
    (np.stack([P, P]), N, r'same shape, got \(2, 3, 3\) and \(3, 3\)'),
    ([['a', 'b', 'c']] * 3, N, r'`points` to be an array of numbers'),
])
def test_bad_shapes(points, normals, match):
    with pytest.raises(GraspError, match=match):
        Grasp(points, normals)


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_non_finite(bad):
    p = P.copy()
    p[2, 1] = bad
    with pytest.raises(GraspError, match=r'`points` must be finite, got .* at index \(2, 1\)'):
        Grasp(p, N)
    n = N.copy()
    n[0, 2] = bad
    with pytest.raises(GraspError, match=r'`normals` must be finite'):
        Grasp(P, n)


def test_zero_normal():
    n = N.copy()
    n[1] = 0
    with pytest.raises(GraspError, match=r'`normals\[1\]` has zero length'):
        Grasp(P, n)


def test_tiny_normals_are_fine():
    g = Grasp(P, N * 1e-300)
    np.testing.assert_allclose(g.normals, Grasp(P, N).normals, rtol=1e-15)


def test_coincident_contacts():
    p = P.copy()
    p[2] = p[0] + 1e-9
    with pytest.raises(GraspError, match=r'`points\[2\]` and `points\[0\]` coincide'):
        Grasp(p, N)


def test_collinear_contacts():
    p = np.array([[0, 0, 0], [1, 0, 0], [3, 1e-8, 0]])
    with pytest.raises(GraspError, match=r'`points` are collinear'):
        Grasp(p, [[0, 1, 0], [0, 0, 1], [0, 1, 1]])


def p_in_contact_plane():
    """Contacts in z = 0 whose tangent planes meet at the single point (0.2, 0.1, 0)."""
    p = np.array([[1.0, 0, 0], [0, 1, 0], [-1, -1, 0]])
    v = np.array([[0.3, 1, 0.2], [1, 0.1, -0.3], [0.2, -0.4, 1]])
    return p, np.cross([0.2, 0.1, 0] - p, v)


def test_p_in_the_contact_plane():
    p, n = p_in_contact_plane()
    with pytest.raises(SingularGraspError, match=r'lies in the plane of the contacts '
                       r'\(singularity margin [\d.e+-]+ < 1e-06\)'):
        Grasp(p, n)


def test_planes_sharing_a_line():
    # every tangent plane contains the line x = 0.5, y = 0 (direction z)
    p = np.array([[0.0, 1, 0], [1, 1, 0.5], [0.5, -2, 1]])
    n = np.cross(p - [0.5, 0, 0], [0, 0, 1])
    with pytest.raises(SingularGraspError, match=r'do not meet in a single point'):
        Grasp(p, n)


def test_singular_is_a_grasp_error():
    assert issubclass(SingularGraspError, GraspError) and issubclass(GraspError, ValueError)


def _tilted(h):
    """Planes meeting at p = (0, 0, h): singular as h -> 0."""
    p = np.array([[1.0, 0, 0], [-0.5, 0.9, 0], [-0.4, -0.8, 0]])
    v = np.array([[0.3, 1, 0.2], [1, 0.1, -0.3], [0.2, -0.4, 1]])
    return p, np.cross([0, 0, h] - p, v)


def test_margin_is_linear_in_the_distance_of_p_to_the_contact_plane():
    m = [Grasp(*_tilted(h)).margin for h in (1e-3, 2e-3, 4e-3)]
    np.testing.assert_allclose(m[1] / m[0], 2, rtol=1e-2)
    np.testing.assert_allclose(m[2] / m[0], 4, rtol=1e-2)


def threshold_h():
    """Find the ``h`` of :func:`_tilted` where the margin crosses the tolerance."""
    def regular(h):
        try:
            Grasp(*_tilted(h))
        except SingularGraspError:
            return False
        return True

    lo, hi = 0.0, 1e-3
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if regular(mid) else (mid, hi)
    return hi


def test_just_inside_and_just_outside_the_threshold():
    # margin ~ c h near h = 0: find h with margin = tolerance, then step off
    hi = threshold_h()
    inside, outside = hi * 1.01, hi * 0.99
    assert Grasp(*_tilted(inside)).margin >= SINGULARITY_TOLERANCE
    with pytest.raises(SingularGraspError, match=r'singularity margin 9\.\d+e-07 < 1e-06'):
        Grasp(*_tilted(outside))
    # the batch flags the same member, and only that one
    P, Nn = zip(_tilted(inside), _tilted(outside))
    assert list(Grasp(np.array(P), np.array(Nn)).status) == [0, 3]


@pytest.mark.parametrize('method, args, match', [
    ('decompose', ([1, 2, 3],), r'`wrench` to have shape \(\.\.\., 6\), got \(3,\)'),
    ('decompose', ([[0] * 6] * 2,), r'`wrench` to have shape \(6,\) for one grasp'),
    ('decompose', ([0, 0, np.nan, 0, 0, 0],), r'`wrench` must be finite'),
    ('friction_wrenches', ([0] * 6, [1, 2]), r'`normal_forces` to have shape'),
    ('friction_wrenches', ([0] * 6, [1, np.inf, 2]), r'`normal_forces` must be finite'),
    ('friction_wrenches', ([0] * 5, [1, 1, 2]), r'`load` to have shape'),
])
def test_bad_wrench_arguments(method, args, match):
    with pytest.raises(GraspError, match=match):
        getattr(Grasp(P, N), method)(*args)


def test_bad_batch_wrench_shape():
    g = Grasp(np.stack([P] * 4), np.stack([N] * 4))
    with pytest.raises(GraspError, match=r'`wrench` to have shape \(6,\) or \(4, 6\)'):
        g.decompose(np.zeros((3, 6)))
    with pytest.raises(GraspError, match=r'`wrench` must be finite'):
        g.decompose(np.full(6, np.nan))
