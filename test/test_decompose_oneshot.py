"""The one-shot ``decompose(points, normals, wrench)``: the Grasp path's answers and errors."""

import warnings

from grasp_friction_node import decompose, Grasp, GraspError, reference, SingularGraspError
from grasps import KINDS, random_grasp
import numpy as np
import pytest
from test_decomposition_errors import _tilted, N, P, threshold_h
from test_decomposition_fastpath import hard_cases


def test_one_grasp_equals_the_grasp_path():
    """All three grasp kinds (parallel planes and planes at infinity too), to rounding."""
    rng = np.random.default_rng(5)
    for k in range(600):
        p, n = random_grasp(rng, list(KINDS)[k % 3])
        w = rng.normal(size=6)
        got = decompose(p, n, w)
        want = Grasp(p, n).decompose(w)
        scale = np.abs(want).max()
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(got, reference.decompose(p, n, w), rtol=0,
                                   atol=1e-9 * scale)
        assert got.shape == (3, 6) and got.dtype == float and got.flags.writeable


def test_the_result_is_a_fresh_array_of_its_own():
    w = np.arange(6.0)
    a, b = decompose(P, N, w), decompose(P, N, w)
    a[0, 0] = 1e9
    assert b[0, 0] != 1e9
    np.testing.assert_array_equal(a[1:], b[1:])


def test_other_input_types_take_the_general_path():
    w = [0.3, -1.0, 2.0, 0.1, 0.0, -0.2]
    want = Grasp(P, N).decompose(w)
    np.testing.assert_array_equal(decompose(P.tolist(), N.tolist(), w), want)
    np.testing.assert_allclose(decompose(P, N, np.array(w)), want, rtol=0, atol=1e-14)
    ip = np.array([[2, 0, 0], [-1, 2, 0], [-1, -2, 1]])
    np.testing.assert_allclose(decompose(ip, -ip, np.ones(6, int)),
                               Grasp(ip, -ip).decompose(np.ones(6)), rtol=0, atol=1e-14)


def test_arrays_other_than_float64_are_converted_as_the_grasp_path_does():
    # (the fused path had read any array through tolist: int64 coordinates as exact Python
    # ints, long doubles as long doubles; the Grasp path converts to float64 first)
    w = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
    ip = np.array([[0, 0, 0], [100, 0, 0], [0, 100, 0]], np.int64) + 2 ** 60
    n = np.array([[1.0, 1.0, 1.0], [-1.0, 1.0, 1.0], [1.0, -1.0, 1.0]])
    with pytest.raises(GraspError, match='coincide'):       # 2**60 + 100 is 2**60 in float64
        Grasp(ip, n)
    with pytest.raises(GraspError, match='coincide'):
        decompose(ip, n, w)
    big = P.astype(np.longdouble) * np.longdouble('1e400')
    if np.isfinite(big).all():          # (where long double is wider than float64)
        with pytest.raises(GraspError, match='`points` must be finite'), \
                warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)     # (numpy's cast to inf)
            decompose(big, N, w)
    for dtype in (np.float32, np.float16, np.longdouble):
        for args in ((P.astype(dtype), N, w), (P, N.astype(dtype), w), (P, N, w.astype(dtype))):
            want = Grasp(*(np.asarray(a, float) for a in args[:2])).decompose(
                np.asarray(args[2], float))
            np.testing.assert_array_equal(decompose(*args), want)


def test_a_batch_equals_the_grasp_path_member_by_member():
    rng = np.random.default_rng(6)
    Pb, Nb = hard_cases(rng, 3000)      # near every boundary: some members not OK
    W = rng.normal(size=(3000, 6))
    g = Grasp(Pb, Nb)
    want = g.decompose(W)
    got = decompose(Pb, Nb, W)
    bad = np.asarray(g.status) != 0
    assert 0 < bad.sum() < 3000
    assert np.isnan(got[bad]).all() and not np.isnan(got[~bad]).any()
    np.testing.assert_array_equal(got[~bad], want[~bad])
    # a wrench broadcast over a batch of shape (2, 5)
    got = decompose(Pb[:10].reshape(2, 5, 3, 3), Nb[:10].reshape(2, 5, 3, 3), W[0])
    np.testing.assert_array_equal(got.reshape(10, 3, 6)[~bad[:10]],
                                  g.decompose(W[0])[:10][~bad[:10]])


@pytest.mark.parametrize('args, match', [
    ((P, N, [0, 0, np.nan, 0, 0, 0]), r'`wrench` must be finite, got nan at index \(2,\)'),
    ((P, N, [1, 2, 3]), r'`wrench` to have shape \(\.\.\., 6\), got \(3,\)'),
    ((P, N, np.zeros((2, 6))), r'`wrench` to have shape \(6,\) for one grasp'),
    ((np.zeros((4, 3)), N, np.zeros(6)), r'`points` to have shape \(\.\.\., 3, 3\)'),
    ((P, np.zeros(3), np.zeros(6)), r'`normals` to have shape \(\.\.\., 3, 3\), got \(3,\)'),
    ((np.stack([P, P]), N, np.zeros(6)), r'same shape, got \(2, 3, 3\) and \(3, 3\)'),
    ((P, N * [[1], [0], [1]], np.zeros(6)), r'`normals\[1\]` has zero length'),
    ((np.stack([P] * 3), np.stack([N] * 3), np.full(6, np.inf)), r'`wrench` must be finite'),
    ((np.stack([P] * 3), np.stack([N] * 3), np.zeros((2, 6))),
     r'`wrench` to have shape \(6,\) or \(3, 6\)'),
])
def test_bad_input_raises_what_the_grasp_path_raises(args, match):
    with pytest.raises(GraspError, match=match):
        decompose(*args)


def test_singular_just_outside_the_threshold_regular_just_inside():
    hi = threshold_h()
    w = np.array([1.0, -2.0, 0.5, 0.1, 0.2, -0.3])
    p, n = _tilted(hi * 1.01)
    np.testing.assert_array_equal(decompose(p, n, w), Grasp(p, n).decompose(w))
    with pytest.raises(SingularGraspError, match=r'singularity margin 9\.\d+e-07 < 1e-06'):
        decompose(*_tilted(hi * 0.99), w)
