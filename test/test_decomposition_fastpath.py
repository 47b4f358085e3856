"""The fast operator, its certificate, and the exact checks it falls back to."""

from grasp_friction_node import _kernel, Grasp, GraspError, GraspStatus, reference
from grasp_friction_node import decomposition
from grasps import KINDS, random_grasp
import numpy as np
import pytest
from test_decomposition_errors import _tilted


def exact_status(P, N):
    """Status of each member by the exact checks alone (unit normals, centroid)."""
    p = np.ascontiguousarray(P.reshape(-1, 9).T)
    with np.errstate(all='ignore'):
        n = decomposition._unit_normals_array(np.ascontiguousarray(N.reshape(-1, 9).T))
        st, margin = Grasp._chunk_status(p, n, _kernel.basis(p, n), decomposition._TOL2)
    return st, margin


def hard_cases(rng, count):
    """Grasps near every boundary: singular, collinear, coincident, odd normal lengths."""
    P, N = [], []
    for k in range(count):
        p, n = random_grasp(rng, list(KINDS)[k % 3], min_margin=0)
        kind = k % 6
        s = 10.0 ** rng.uniform(-9, -3)
        if kind == 0:                           # p towards the contact plane
            p, n = _tilted(s * rng.choice([-1, 1]))
        elif kind == 1:                         # nearly collinear contacts
            p[2] = p[0] + (p[1] - p[0]) * rng.uniform(-2, 2) + s * rng.normal(size=3)
        elif kind == 2:                         # nearly coincident contacts
            p[1] = p[0] + s * rng.normal(size=3)
        elif kind == 3:                         # normals of very different lengths
            n = n * 10.0 ** rng.uniform(-60, 60, size=(3, 1))
        elif kind == 4:                         # planes nearly sharing a line
            d = rng.normal(size=3)
            q = rng.normal(size=3)
            n = np.cross(p - q, d) + s * rng.normal(size=(3, 3))
        P.append(p)
        N.append(n)
    return np.array(P), np.array(N)


def test_the_six_denominators_are_one_number():
    # the identity the operator uses: [xi_i|Sigma_i] = -[eta_i|S_i], the same for all i
    rng = np.random.default_rng(4)
    for kind in KINDS:
        p, n = random_grasp(rng, kind)
        b = _kernel.basis(p.ravel().tolist(), (n / np.linalg.norm(n, axis=1)[:, None])
                          .ravel().tolist())
        den_xi, den_eta = np.array(b[11]), np.array(b[12])
        np.testing.assert_allclose(den_xi, den_xi[0], rtol=1e-12)
        np.testing.assert_allclose(den_eta, -den_xi, rtol=1e-12)


def test_certificate_never_passes_a_member_the_exact_checks_reject():
    rng = np.random.default_rng(21)
    P, N = hard_cases(rng, 3000)
    p = np.ascontiguousarray(P.reshape(-1, 9).T)
    n = np.ascontiguousarray(N.reshape(-1, 9).T)
    with np.errstate(all='ignore'):
        _, *checks = _kernel.operator(p, n)
        fast = decomposition._regular(*checks)
    st, _ = exact_status(P, N)
    assert fast.sum() > 500 and (~fast).sum() > 500        # both sides are exercised
    assert (st[fast] == GraspStatus.OK).all()


def test_batch_and_single_decide_as_the_exact_checks():
    rng = np.random.default_rng(22)
    P, N = hard_cases(rng, 600)
    st, margin = exact_status(P, N)
    g = Grasp(P, N)
    assert (g.status == st).all()
    np.testing.assert_array_equal(g.margin, margin)
    for i in range(len(P)):
        try:
            one = Grasp(P[i], N[i])
        except GraspError:
            assert st[i] != GraspStatus.OK
        else:
            assert st[i] == GraspStatus.OK
            assert one.margin == pytest.approx(margin[i], rel=1e-12)


def test_members_past_the_certificate_are_still_decomposed_exactly():
    # regular grasps the certificate cannot vouch for (tiny or huge normals, a margin
    # just above the tolerance) take the exact path, in a batch and alone
    rng = np.random.default_rng(23)
    p, n = random_grasp(rng)
    cases = [(p, n * 1e-300), (p, n * 1e200), (p, n * [[1e-80], [1], [1e80]]),
             _tilted(3e-6), (p, n)]
    P, N = np.array([c[0] for c in cases]), np.array([c[1] for c in cases])
    W = rng.normal(size=(len(cases), 6))
    g = Grasp(P, N)
    assert (g.status == GraspStatus.OK).all()
    F, Fw = g.decompose(W), g.friction_wrenches(W, [1.0, 2.0, 3.0])
    for i, (pi, ni) in enumerate(cases):
        one = Grasp(pi, ni)
        tol = 1e-12 if i != 3 else 1e-8         # case 3: margin ~1e-6 amplifies rounding
        scale = np.abs(F[i]).max()
        np.testing.assert_allclose(F[i], one.decompose(W[i]), rtol=0, atol=tol * scale)
        np.testing.assert_allclose(Fw[i], one.friction_wrenches(W[i], [1.0, 2.0, 3.0]),
                                   rtol=0, atol=tol * np.abs(Fw[i]).max())
        H = reference.decompose(pi, one.normals, W[i])        # the oracle needs sane lengths
        assert np.abs(F[i] - H).max() <= 1e3 * tol * np.abs(H).max()
    # a second pass over the batch patches the same members
    np.testing.assert_array_equal(g.decompose(W), F)


@pytest.mark.parametrize('m', [1, 2, 4095, 4096, 4097])
def test_batch_kernels_match_the_straight_line_ones(m):
    rng = np.random.default_rng(m)
    p = rng.normal(size=(9, m))
    n = rng.normal(size=(9, m))
    W = rng.normal(size=(6, m))
    op, *checks = _kernel.operator(p, n)
    S = np.empty((_kernel.OPERATOR_ROWS, m))
    op2, *checks2 = _kernel.operator_into(p.copy(), n.copy(), S)
    for a, b in zip(tuple(op) + tuple(checks), tuple(op2) + tuple(checks2)):
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-300)
    out = np.empty((18, m))
    _kernel.apply_into(op2, W, out, np.empty((_kernel.APPLY_ROWS, m)))
    ref = np.array(_kernel.apply(op, W))
    assert np.abs(out - ref).max() <= 1e-12 * np.abs(ref).max()


def test_the_batch_copies_its_inputs():
    rng = np.random.default_rng(24)
    P, N = (np.array(a) for a in zip(*[random_grasp(rng) for _ in range(3)]))
    W = rng.normal(size=6)
    g = Grasp(P, N)
    F = g.decompose(W)
    P[:] = 0.0
    N[:] = np.nan
    np.testing.assert_array_equal(g.decompose(W), F)


def test_reused_blocks_hold_the_new_batch():
    # a freed batch's blocks go to the next batch of the same size
    rng = np.random.default_rng(25)
    cases = [random_grasp(rng) for _ in range(6)]
    P1, N1 = (np.array(a) for a in zip(*cases[:3]))
    P2, N2 = (np.array(a) for a in zip(*cases[3:]))
    W = rng.normal(size=(3, 6))
    expect = Grasp(P2, N2).decompose(W)
    g1 = Grasp(P1, N1)
    first = g1.decompose(W)
    del g1
    g2, g3 = Grasp(P2, N2), Grasp(P1, N1)          # both alive: distinct blocks
    np.testing.assert_array_equal(g2.decompose(W), expect)
    np.testing.assert_array_equal(g3.decompose(W), first)
