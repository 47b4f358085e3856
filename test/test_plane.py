"""
The contact plane's structure of the friction map, and the closed-form unbounded best effort.

(:mod:`grasp_friction_node._plane`.) Two-way checks: the split against the decomposition
and the contact plane's geometry; the closed form against the ratio iteration it replaces,
against finite squeezes that come close to it, and between its float and array code.
"""

import math

from grasp_friction_node import _plane, _socp, Grasp, GraspError, min_normal_forces
from grasps import random_grasp
import numpy as np
import pytest


def _cones(g, load, mu=1.2, hi=math.inf):
    """Build the ratio problem's :class:`_socp.Cones` of a batch (unscaled, weights ``mu``)."""
    gg, GG = g.friction_affine(load)
    B = len(load)
    return _socp.Cones([[gg[:, i, a] for a in range(2)] for i in range(3)],
                       [[[GG[:, i, a, j] for j in range(3)] for a in range(2)]
                        for i in range(3)],
                       [np.full(B, mu)] * 3, [np.zeros(B)] * 3, [np.full(B, hi)] * 3)


def _bench_like(rng, B):
    """Draw the bench's mixed batch: contacts on a sphere, normals tilted, holdable-ish loads."""
    P, n = [], []
    while len(P) < B:
        p = rng.normal(size=(3, 3))
        p = 0.05 * p / np.linalg.norm(p, axis=1, keepdims=True)
        nn = -p / 0.05 + 0.4 * rng.normal(size=(3, 3))
        try:
            g = Grasp(p, nn)
        except GraspError:          # (a singular draw, as the bench's generator skips)
            continue
        if g.margin > 1e-2:
            P.append(p)
            n.append(nn)
    g = Grasp(np.stack(P), np.stack(n))
    c = rng.uniform(0.5, 2.0, size=(B, 3))
    load = -np.einsum('bj,bjk->bk', c, g.nu) + 0.3 * rng.normal(size=(B, 6)) * np.r_[
        1, 1, 1, 0.05, 0.05, 0.05]
    return g, load


@pytest.fixture(scope='module')
def infeasible():
    """Return the members of a bench-like batch that ``mu = 1.2`` cannot hold, and their cones."""
    g, load = _bench_like(np.random.default_rng(5), 3000)
    bad = min_normal_forces(g, load, 1.2).status == 'infeasible'
    gi = Grasp(g.points[bad], g.normals[bad])
    return gi, load[bad], _cones(gi, load[bad])


def test_friction_across_the_contact_plane_depends_on_the_own_force_only():
    rng = np.random.default_rng(3)
    kinds = ('generic', 'parallel', 'infinity')
    pts, nrm = zip(*[random_grasp(rng, kinds[k % 3]) for k in range(300)])
    g = Grasp(np.stack(pts), np.stack(nrm))
    ok = np.asarray(g.status) == 0
    g = Grasp(g.points[ok], g.normals[ok])
    B = int(ok.sum())
    load = rng.normal(size=(B, 6))
    cones = _cones(g, load)
    a, b, c, h, par = _plane.split(cones, _socp.BATCH)
    assert par.all()
    # the parts rebuild f_j(N) = g_j + G_j N ...
    N = rng.uniform(0.0, 5.0, size=(B, 3))
    gg, GG = g.friction_affine(load)
    f = gg + np.einsum('biaj,bj->bia', GG, N)
    for j in range(3):
        across = a[j] + b[j] * N[:, j]
        along = c[j] + sum(h[j][k] * N[:, k] for k in range(3))
        np.testing.assert_allclose(np.hypot(across, along), np.linalg.norm(f[:, j], axis=1),
                                   rtol=1e-10, atol=1e-12 * np.abs(f).max())
    # ... and the part along d_j lies in the contact plane (the moment argument)
    P = g.points
    n_pi = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    n_pi /= np.linalg.norm(n_pi, axis=1, keepdims=True)
    T = g.tangent_frames                    # (B, 3, 2, 3)
    for j in range(3):
        k = (j + 1) % 3
        col = GG[:, j, :, k]                # parallel to d_j
        d3 = np.einsum('ba,bad->bd', col, T[:, j])
        d3 /= np.linalg.norm(d3, axis=1, keepdims=True)
        assert np.abs(np.einsum('bd,bd->b', d3, n_pi)).max() < 1e-9


def _iteration(cones):
    """Run the ratio iteration with the closed form switched off."""
    real = _plane.unbounded_infimum

    def none(c, ops):
        out = real(c, ops)
        return np.zeros_like(out[0]), out[1], out[2]
    _plane.unbounded_infimum = none
    try:
        return _socp.min_max_ratio(cones, _socp.BATCH)
    finally:
        _plane.unbounded_infimum = real


def test_closed_form_infimum_is_the_iterations(infeasible):
    _, _, cones = infeasible
    settled, rho, y = _plane.unbounded_infimum(cones, _socp.BATCH)
    rho_it, _, fin_it = _iteration(cones)[:3]
    apex = settled & (np.stack(y, -1) == 0.0).any(axis=1)
    # both forms occur: a finger's own friction across the plane sets it (a segment of
    # directions), and one finger stays finite (an apex)
    assert (settled & ~apex).sum() >= 5 and apex.sum() >= 5
    # the iteration reaches an unbounded squeeze there too, and never a lower ratio (it
    # stops up to 2e-8 above)
    assert not fin_it[settled].any()
    assert (rho[settled] <= rho_it[settled] * (1 + 1e-12)).all()
    np.testing.assert_allclose(rho[settled], rho_it[settled], rtol=1e-7)
    # most of the unbounded ones are settled (748 of 760 on the 100 000-member bench)
    assert settled.sum() >= 0.8 * (~fin_it).sum()
    # and the whole iteration agrees on the others (the closed form ends members early)
    rho_all, _, fin_all = _socp.min_max_ratio(cones, _socp.BATCH)[:3]
    assert (fin_all == fin_it).all()
    np.testing.assert_allclose(rho_all, rho_it, rtol=1e-7)


def test_finite_squeezes_approach_the_closed_form_from_above(infeasible):
    _, _, cones = infeasible
    settled, rho, y = _plane.unbounded_infimum(cones, _socp.BATCH)
    a, b, c, h, _ = _plane.split(cones, _socp.BATCH)
    Y = np.stack(y, -1)
    rng = np.random.default_rng(8)
    for m in np.flatnonzero(settled):
        cm = _socp.cones_member(cones, m)
        # no finite command does better (random forces over nine decades)
        N = 10.0 ** rng.uniform(-3, 6, size=(200, 3))
        worst = np.max(_socp.ratios(cm, list(N.T), _socp.BATCH), axis=0)
        assert worst.min() >= rho[m] * (1 - 1e-12)
        # a squeeze along y, the finite finger (at an apex) zeroing its friction along the
        # plane, comes within ~N_i / t of it
        t = 1e12
        Nm = t * Y[m]
        i = np.flatnonzero(Y[m] == 0.0)
        if i.size:
            i = int(i[0])
            ai, bi = a[i][m], b[i][m]
            Nm[i] = -ai / bi if ai * bi < 0 else 1e6
            k = (i + 1) % 3
            Nm[k] -= (c[i][m] + sum(h[i][q][m] * Nm[q] for q in range(3))) / h[i][k][m]
        q = max(_socp.ratios(cm, list(Nm), _socp.SCALAR))
        assert rho[m] <= q <= rho[m] * (1 + 1e-5)


def test_closed_form_floats_equal_arrays(infeasible):
    _, _, cones = infeasible
    settled, rho, y = _plane.unbounded_infimum(cones, _socp.BATCH)
    for m in range(len(rho)):
        s1, r1, y1 = _plane.unbounded_infimum(_socp.cones_member(cones, m), _socp.SCALAR)
        assert s1 == settled[m]
        if s1:
            assert r1 == pytest.approx(rho[m], rel=1e-15)
            np.testing.assert_allclose(y1, [v[m] for v in y], rtol=0, atol=1e-12)


def test_closed_form_needs_every_force_unlimited(infeasible):
    gi, load, cones = infeasible
    assert _plane.unbounded_infimum(cones, _socp.BATCH)[0].any()
    limited = _cones(gi, load, hi=1e3)
    assert not _plane.unbounded_infimum(limited, _socp.BATCH)[0].any()
    one = _socp.cones_member(limited, 0)
    assert _plane.unbounded_infimum(one, _socp.SCALAR)[0] is False


def test_one_grasp_and_batch_agree_where_the_closed_form_settles(infeasible):
    gi, load, cones = infeasible
    settled = _plane.unbounded_infimum(cones, _socp.BATCH)[0]
    rb = min_normal_forces(gi, load, 1.2)
    for m in np.flatnonzero(settled)[:20]:
        r1 = min_normal_forces(Grasp(gi.points[m], gi.normals[m]), load[m], 1.2)
        assert r1.status == rb.status[m] == 'infeasible' and r1.best_effort
        assert np.isnan(r1.normal_forces).all() and np.isnan(rb.normal_forces[m]).all()
        assert r1.required_mu == pytest.approx(rb.required_mu[m], rel=1e-12)


def test_an_antipodal_tie_is_settled_with_both_cones(monkeypatch):
    # two fingers at the same worst ratio at the apex (an antipodal pair, the third finger
    # finite): the second cone's multiplier joins the certificate; without it the
    # iteration crept to 6.5e-8 above the infimum for one grasp, 2e-9 for the batch
    from test_grip import _batch_cones, _infeasible_batch
    P, n, L = _infeasible_batch(np.random.default_rng(12), 60)
    cones = _batch_cones(Grasp(P, n), L, 0.5)
    settled, rho, y = _plane.unbounded_infimum(cones, _socp.BATCH)
    with monkeypatch.context() as m:
        m.setattr(_plane, 'TIE_MULTIPLIERS', ())
        alone = _plane.unbounded_infimum(cones, _socp.BATCH)[0]
    assert (alone <= settled).all()
    tie = np.flatnonzero(settled & ~alone)
    assert tie.size >= 1
    rho_it, _, fin_it = _iteration(cones)[:3]
    for j in tie:
        cm = _socp.cones_member(cones, j)
        Y = [v[j] for v in y]
        q = sorted(_socp.ratios_ys(cm, Y, 0.0, _socp.SCALAR))
        assert min(Y) == 0.0 and q[0] == 0.0
        assert q[1] == pytest.approx(rho[j], rel=1e-12)
        assert q[2] == pytest.approx(rho[j], rel=1e-12)
        assert not fin_it[j] and rho[j] <= rho_it[j] * (1 + 1e-12)
        assert rho[j] == pytest.approx(rho_it[j], rel=1e-7)
        one = _socp.min_max_ratio(cm, _socp.SCALAR)
        assert not one[2] and one[0] == pytest.approx(rho[j], rel=1e-14)


def test_a_lower_limit_can_keep_the_finite_finger_from_the_apex(infeasible):
    # the apex value needs finger i at N_i = -a_i / b_i where |b_i| / w_i is above it (its
    # friction across the plane must vanish); a min_force above that forbids it, and the
    # least worst ratio is higher (an oracle case: 0.2062 reported, 0.3847 the least)
    _, _, cones = infeasible
    settled, rho, y = _plane.unbounded_infimum(cones, _socp.BATCH)
    a, b, _, _, _ = _plane.split(cones, _socp.BATCH)
    Y = np.stack(y, -1)
    found = 0
    for m in np.flatnonzero(settled):
        i = np.flatnonzero(Y[m] == 0.0)
        if not i.size:
            continue
        i = int(i[0])
        ai, bi, w = a[i][m], b[i][m], cones.w[i][m]
        if not (ai * bi < 0 and abs(bi) / w > rho[m] * 1.01):
            continue
        found += 1
        cm = _socp.cones_member(cones, m)
        # past N_i = -a_i / b_i the ratio rises towards |b_i| / w_i: a limit where it is
        # halfway between rho and that
        q = 0.5 * (1.0 + rho[m] * w / abs(bi))
        lo = (-ai / bi) / (1.0 - q)
        limited = _socp.Cones(cm.g, cm.G, cm.w, [lo] * 3, cm.hi)
        s1, r1, _ = _plane.unbounded_infimum(limited, _socp.SCALAR)
        assert not s1
        out = _socp.min_max_ratio(limited, _socp.SCALAR)
        assert out[0] > rho[m] * (1 + 1e-6)
        # finger i alone: |a_i / N_i + b_i| / w_i is least at N_i = lo there
        assert out[0] >= abs(ai / lo + bi) / w * (1 - 1e-12)
    assert found >= 1


# A review's member (an antipodal pair, equal mu): |b_0| / w_0 == |b_1| / w_1 to the last
# bit, a_0 b_0 < 0 < a_1 b_1. The batch settled it through finger 1, one grasp tried only
# the first of the tied fingers and iterated instead, to a ratio 33 % higher.
TIE_G = [[-52676962.14564142, 34056420.07958945], [24612554.178320725, 26934224.783959106],
         [24378323.480250746, -14256894.278490843]]
TIE_GG = [[[6.001032495480652, -4.618489824546766, 3.974550106714027],
           [-3.7718667490240105, 3.6652201157390603, -3.154191425239454]],
          [[-3.440174941644119, 2.057632270710233, -2.1549367374029904],
           [-2.7301128457098742, 2.6234662124249235, -1.7101515383006476]],
          [[-2.560857553836534, 2.5608575538365344, -1.819613369311037],
           [1.4440398869388058, -1.4440398869388058, 1.0417539033141368]]]


def test_tied_fingers_settle_alike_in_floats_and_arrays():
    one = _socp.Cones(TIE_G, TIE_GG, [0.2] * 3, [0.0] * 3, [math.inf] * 3)
    many = _socp.batch_of_one(one)
    a, b, _, _, _ = _plane.split(one, _socp.SCALAR)
    assert abs(b[0]) == abs(b[1]) and a[0] * b[0] < 0 < a[1] * b[1]
    s1, r1, _ = _plane.unbounded_infimum(one, _socp.SCALAR)
    sb, rb, _ = _plane.unbounded_infimum(many, _socp.BATCH)
    assert s1 and sb[0] and r1 == rb[0]
    assert _socp.min_max_ratio(one, _socp.SCALAR)[0] == pytest.approx(r1, rel=1e-15)
