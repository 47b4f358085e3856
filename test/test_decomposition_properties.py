"""Tier 2: properties of the decomposition, each checked two ways."""

from grasp_friction_node import Grasp, GraspStatus, reference
from grasp_friction_node.screws import moment_about, omega, reciprocal
from grasps import generic, grasps, KINDS, random_grasp, rotation
from hypothesis import given, settings
import numpy as np
import pytest
from test_decomposition_errors import p_in_contact_plane

# (on top of the profile conftest.py loads: derandomised under CI)
settings.register_profile('grasp', parent=settings(), deadline=None, max_examples=150)
settings.load_profile('grasp')


def rel_err(a, b):
    return np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)


@given(grasps())
def test_parts_sum_to_the_whole(case):
    p, n, w, _ = case
    F = Grasp(p, n).decompose(w)
    assert rel_err(F.sum(axis=0), w) < 1e-11


@given(grasps())
def test_each_part_is_a_friction_force(case):
    # definition 2: zero moment about p_i, force orthogonal to nu_i ([F_i|Omega nu_i] = 0)
    p, n, w, _ = case
    g = Grasp(p, n)
    F = g.decompose(w)
    scale = np.abs(F).max()
    assert np.abs(moment_about(F, p)).max() < 1e-11 * scale * (1 + np.abs(p).max())
    assert np.abs(reciprocal(F, omega(g.nu))).max() < 1e-11 * scale


@given(grasps())
def test_agrees_with_holzmann_mccarthy(case):
    p, n, w, _ = case
    assert rel_err(Grasp(p, n).decompose(w), reference.decompose(p, n, w)) < 1e-9


@given(grasps())
def test_projections_are_idempotent_and_complementary(case):
    p, n, w, _ = case
    g = Grasp(p, n)
    F = g.decompose(w)
    for i in range(3):
        Fi = g.decompose(F[i])
        expect = np.zeros((3, 6))
        expect[i] = F[i]
        assert np.abs(Fi - expect).max() < 1e-10 * np.abs(F).max()


@given(grasps())
def test_bases_are_biorthogonal(case):
    # Remark 1: (S, Sigma) and (xi, eta) are biorthogonal under [.|.]
    p, n, _, _ = case
    g = Grasp(p, n)
    primal = np.concatenate([g.xi, g.eta])          # xi_1..3, eta_1..3
    dual = np.concatenate([g.Sigma, g.S])           # Sigma_1..3, S_1..3
    M = reciprocal(primal[:, None, :], dual[None, :, :])
    off = M - np.diag(np.diag(M))
    assert np.abs(off).max() < 1e-10 * np.abs(np.diag(M)).max()
    assert np.all(np.abs(np.diag(M)) > 1e-6)
    # and they are bases of F_i: xi_i, eta_i in F_i
    for s in (g.xi, g.eta):
        assert np.abs(moment_about(s, p)).max() < 1e-10 * (1 + np.abs(p).max())
        assert np.abs(reciprocal(s, omega(g.nu))).max() < 1e-12


@given(grasps())
def test_invariant_under_rigid_motion(case):
    p, n, w, seed = case
    rng = np.random.default_rng(seed + 1)
    R, t = rotation(rng), rng.normal(size=3) * 5

    def move(wr):
        f, m = R @ wr[..., :3].T, R @ wr[..., 3:].T
        return np.concatenate([f.T, (m + np.cross(t, f.T).T).T], axis=-1)

    g, h = Grasp(p, n), Grasp(p @ R.T + t, n @ R.T)
    assert abs(g.margin - h.margin) < 1e-9
    assert rel_err(h.decompose(move(w)), move(g.decompose(w))) < 1e-9


@pytest.mark.parametrize('e', [-88, -80, -60, -40, 40, 60, 80, 88])
def test_invariant_under_any_scale_float64_covers(e):
    # a power of 2 times the grasp: the same margin and parts (moments scaled) to the last
    # bits, for one grasp, the one-shot function and a batch. (The exact checks had
    # overflowed from 1e52 m: a NaN margin, a regular grasp called singular.)
    from grasp_friction_node import decompose
    rng = np.random.default_rng(e + 100)
    c = 2.0 ** round(e * 3.321928)
    for kind in KINDS:
        p, n = random_grasp(rng, kind)
        w = rng.normal(size=6)
        g, gs = Grasp(p, n), Grasp(p * c, n)
        ws = w * np.array([1, 1, 1, c, c, c])
        assert abs(gs.margin - g.margin) <= 1e-12 * g.margin
        F = g.decompose(w) * np.array([1, 1, 1, c, c, c])
        for Fs in (gs.decompose(ws), decompose(p * c, n, ws),
                   Grasp((p * c)[None], n[None]).decompose(ws)[0]):
            assert rel_err(Fs[:, :3], F[:, :3]) < 1e-12
            assert rel_err(Fs[:, 3:], F[:, 3:]) < 1e-12
        gb = Grasp((p * c)[None], n[None])
        assert gb.status[0] == GraspStatus.OK and abs(gb.margin[0] - g.margin) <= 1e-12


@pytest.mark.parametrize('scale', [1e-95, 1e-120, 1e-310, 1e95, 1e200])
def test_a_grasp_beyond_the_size_range_is_refused(scale):
    from grasp_friction_node import decompose, GraspError
    from grasp_friction_node.decomposition import SIZE_RANGE
    assert SIZE_RANGE == (1e-90, 1e90)
    p, n = random_grasp(np.random.default_rng(3), 'generic')
    with pytest.raises(GraspError, match=r'`points` are spread over .* m .* supported: '
                                         r'1e-90 to 1e\+90 m'):
        Grasp(p * scale, n)
    with pytest.raises(GraspError, match='`points` are spread over'):
        decompose(p * scale, n, np.ones(6))
    g = Grasp(np.stack([p, p * scale]), np.stack([n, n]))
    assert g.status.tolist() == [GraspStatus.OK, GraspStatus.INVALID]
    F = g.decompose(np.ones(6))
    assert np.isfinite(F[0]).all() and np.isnan(F[1]).all()


@given(grasps())
def test_invariant_under_change_of_units(case):
    p, n, w, _ = case
    g = Grasp(p, n)
    mm = Grasp(p * 1000, n * 7.5)                  # lengths in mm, normals of any length
    w_mm = w * np.array([1, 1, 1, 1000, 1000, 1000])        # N and N*mm
    assert abs(g.margin - mm.margin) < 1e-12
    F, F_mm = g.decompose(w), mm.decompose(w_mm)
    assert rel_err(F_mm[:, :3], F[:, :3]) < 1e-9
    assert rel_err(F_mm[:, 3:] / 1000, F[:, 3:]) < 1e-9
    assert rel_err(g.decompose(w * 1000), F * 1000) < 1e-12            # forces in mN


@given(grasps())
def test_friction_wrenches_balance_the_load(case):
    p, n, w, seed = case
    N = np.random.default_rng(seed).uniform(0, 20, size=3)
    g = Grasp(p, n)
    F = g.friction_wrenches(w, N)
    residual = w + N @ g.nu + F.sum(axis=0)                  # eq. (2)
    assert np.abs(residual).max() < 1e-10 * (np.abs(w).max() + N.max())
    assert np.abs(moment_about(F, p)).max() < 1e-9 * np.abs(F).max() * (1 + np.abs(p).max())


@pytest.mark.parametrize('kind', list(KINDS))
def test_batch_equals_loop(kind):
    rng = np.random.default_rng(11)
    cases = [random_grasp(rng, kind) for _ in range(50)]
    P = np.array([c[0] for c in cases]).reshape(5, 10, 3, 3)
    N = np.array([c[1] for c in cases]).reshape(5, 10, 3, 3)
    W = rng.normal(size=(5, 10, 6))
    Nf = rng.uniform(0, 5, size=(5, 10, 3))
    g = Grasp(P, N)
    assert g.shape == (5, 10)
    assert (g.status == GraspStatus.OK).all()
    F, Ff = g.decompose(W), g.friction_wrenches(W, Nf)
    for a in range(5):
        for b in range(10):
            one = Grasp(P[a, b], N[a, b])
            assert abs(one.margin - g.margin[a, b]) < 1e-12
            np.testing.assert_allclose(F[a, b], one.decompose(W[a, b]), rtol=0, atol=1e-11)
            np.testing.assert_allclose(Ff[a, b], one.friction_wrenches(W[a, b], Nf[a, b]),
                                       rtol=0, atol=1e-10)
    for name in ('nu', 'xi', 'eta', 'S', 'Sigma', 'p', 'tangent_frames'):
        one = getattr(Grasp(P[2, 3], N[2, 3]), name)
        np.testing.assert_allclose(getattr(g, name)[2, 3], one, atol=1e-12, err_msg=name)


def test_parallel_planes_give_a_couple():
    # two fingers facing each other on a box: Pi_1 || Pi_2, so S_3 = Omega nu_1
    p = np.array([[0, 0.03, 0.01], [0.01, -0.03, 0], [0.05, 0, 0]])
    n = np.array([[0, -1, 0], [0, 1, 0], [-1, 0, 0]])
    g = Grasp(p, n)
    S3 = g.S[2]
    np.testing.assert_allclose(np.abs(S3), np.abs(omega(g.nu[0])), atol=1e-15)
    assert g.p[3] == 0                                     # the planes meet at infinity
    w = np.array([0.3, -1, 2, 0.01, 0.02, -0.03])
    assert rel_err(g.decompose(w), reference.decompose(p, n, w)) < 1e-12


def test_tangent_frames_and_affine_friction():
    rng = np.random.default_rng(5)
    p, n = random_grasp(rng)
    g = Grasp(p, n)
    T = g.tangent_frames
    np.testing.assert_allclose(np.einsum('iad,ibd->iab', T, T), np.broadcast_to(np.eye(2),
                               (3, 2, 2)), atol=1e-14)
    np.testing.assert_allclose(np.einsum('iad,id->ia', T, g.normals), 0, atol=1e-14)
    load, N = rng.normal(size=6), rng.uniform(1, 3, size=3)
    gg, G = g.friction_affine(load)
    f = gg + G @ N
    F = g.friction_wrenches(load, N)
    np.testing.assert_allclose(np.einsum('iad,ia->id', T, f), F[:, :3], atol=1e-11)


def test_batch_reports_bad_members_without_raising():
    rng = np.random.default_rng(2)
    p, n = random_grasp(rng)
    P = np.stack([p] * 5)
    N = np.stack([n] * 5)
    P[1, 0, 0] = np.nan                                   # invalid
    N[2, 1] = 0                                           # zero normal
    P[3, 1] = P[3, 0]                                     # coincident contacts
    P[4], N[4] = p_in_contact_plane()                     # singular
    g = Grasp(P, N)
    assert list(g.status) == [GraspStatus.OK, GraspStatus.INVALID, GraspStatus.INVALID,
                              GraspStatus.DEGENERATE, GraspStatus.SINGULAR]
    F = g.decompose(np.ones(6))
    assert np.isfinite(F[0]).all() and np.isnan(F[1:]).all()
    assert g.margin[0] > 0 and (g.margin[1:] == 0).all()


def test_generic_helper_is_not_trivially_symmetric():
    # guard for the strategies: the generic kind really gives finite, off-plane p
    rng = np.random.default_rng(0)
    g = Grasp(*random_grasp(rng))
    assert g.p[3] == 1 and 0 < g.margin < 1.5
    assert generic(rng)[0].shape == (3, 3)


@pytest.mark.parametrize('kind', list(KINDS))
def test_agrees_with_holzmann_mccarthy_on_many_grasps(kind):
    # 5000 grasps of each kind at once through the batched path (hypothesis above
    # covers the single path); 1e-9 relative wherever the margin exceeds 1e-2
    rng = np.random.default_rng(sum(map(ord, kind)))
    cases = [KINDS[kind](rng) for _ in range(5000)]
    P, N = np.array([c[0] for c in cases]), np.array([c[1] for c in cases])
    W = rng.normal(size=(5000, 6))
    g = Grasp(P, N)
    good = (g.status == GraspStatus.OK) & (g.margin > 1e-2)
    assert good.sum() > 4500
    F, H = g.decompose(W)[good], reference.decompose(P[good], N[good], W[good])
    err = np.abs(F - H).max(axis=(1, 2)) / np.abs(H).max(axis=(1, 2))
    assert err.max() < 1e-9
