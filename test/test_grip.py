"""
Minimum normal forces: worked examples, failure modes, properties (grip.py, _socp.py).

Tier 1: answers argued by hand (the paper's Example 2, an antipodal-plus-one grasp).
Tier 2: properties checked two ways (batch vs. loop, warm vs. cold, the contract with the
decomposition, rigid motions, scaling). Tier 3: every bad argument raises ``GraspError``
naming it. The comparison with an independent solver is in ``test_grip_oracle.py``.

"""

import math

from grasp_friction_node import Grasp, GraspError
from grasp_friction_node.grip import _FAST_WARM, _Warm
from grasp_friction_node.grip import FEASIBILITY_TOLERANCE, min_normal_forces, OBJECTIVES
from grasps import random_grasp, rotation
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

WEIGHT = [0.0, 0.0, -10.0, 0.0, 0.0, 0.0]


def cylinder():
    """Build the paper's Example 2: unit cylinder, contacts at 0, 120, 240 deg in z = 0."""
    a = np.radians([0.0, 120.0, 240.0])
    p = np.stack([np.cos(a), np.sin(a), 0.0 * a], axis=1)
    return Grasp(p, -p)


def antipodal_plus_one(r=0.05):
    """Fingers 1, 2 pinch along x; finger 3 pushes along -y; contacts in z = 0."""
    p = np.array([[r, 0.0, 0.0], [-r, 0.0, 0.0], [0.0, r, 0.0]])
    n = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    return Grasp(p, n)


def check_solution(grasp, load, res, mu, s=1.0, lo=0.0, hi=math.inf, tol=1e-9, member=None):
    """Equilibrium, friction wrenches in their subspaces, cones and limits, to ``tol``."""
    N = res.normal_forces
    F = res.friction_wrenches
    if member is not None:
        N, F = N[member], F[member]
    scale = max(np.abs(load).max(), np.abs(N).max(), 1e-300)
    nu = grasp.nu
    resid = np.asarray(load) + N @ nu + F.sum(axis=0)          # eq. (2)
    assert np.abs(resid).max() <= tol * scale * 10
    n, p = grasp.normals, grasp.points
    assert np.abs(np.einsum('id,id->i', F[:, :3], n)).max() <= tol * scale     # in Pi_i
    assert np.abs(F[:, 3:] - np.cross(p, F[:, :3])).max() <= tol * scale * 10  # through p_i
    k = np.broadcast_to(mu, (3,)) / s
    assert (np.linalg.norm(F[:, :3], axis=1) <= k * N + tol * scale).all()
    assert (N >= np.broadcast_to(lo, (3,)) - tol * scale).all()
    assert (N <= np.broadcast_to(hi, (3,)) + tol * scale).all()


# ---------------------------------------------------------------- tier 1: worked
@pytest.mark.parametrize('objective', OBJECTIVES)
@pytest.mark.parametrize('mu, s', [(0.5, 1.0), (0.3, 2.0), (1.2, 1.5)])
def test_cylinder_example_2(objective, mu, s):
    """
    Each finger carries a third of the weight by friction: ``N_i = (10/3) s / mu``.

    The normals lie in the plane of the contacts and sum to zero, so an equal squeeze
    ``N (nu_1 + nu_2 + nu_3) = 0`` leaves the equilibrium unchanged; the vertical
    friction ``10/3`` at each finger (the paper's ``x_i = -5 / 1.5``) cannot be reduced
    by any squeeze (only the in-plane friction depends on ``N``), so the cone of every
    finger is tight at the smallest equal ``N``, and unequal forces only add in-plane
    friction: the answer is the same for every objective.

    """
    g = cylinder()
    assert np.abs(g.nu.sum(axis=0)).max() < 1e-12        # the squeeze is internal
    res = min_normal_forces(g, WEIGHT, mu, safety_factor=s, objective=objective)
    want = 10.0 / 3.0 * s / mu
    assert res.status == 'optimal' and not res.best_effort
    np.testing.assert_allclose(res.normal_forces, want, rtol=1e-9)
    # the paper's friction forces (printed for the decomposition of X): F_i = -P_i(X),
    # i.e. +10/3 upwards at each finger, moment p_i x F_i
    F = res.friction_wrenches
    np.testing.assert_allclose(F[:, :3], [[0, 0, 10 / 3]] * 3, atol=1e-9)
    np.testing.assert_allclose(F[:, 3:], np.cross(g.points, F[:, :3]), atol=1e-9)
    np.testing.assert_allclose(res.friction_use, 1.0 / s, rtol=1e-9)
    np.testing.assert_allclose(res.slip_margin, 1.0 - 1.0 / s, atol=1e-9)
    # any mu > 0 does with enough squeeze
    assert res.required_mu == 0.0
    check_solution(g, WEIGHT, res, mu, s)


@pytest.mark.parametrize('k1', [0.05, 1e-3, 1e-6])
def test_cylinder_with_one_slippery_finger(k1):
    """
    Example 2 with ``mu = (k1, 0.5, 0.5)``: thin cone at finger 1, down to the least accepted.

    Each finger's vertical friction is ``a = 10/3`` whatever the squeeze (the normals lie in
    the plane of the contacts), so ``N_1 >= a / k1``, tight with no in-plane friction at
    finger 1 (symmetry). Fingers 2 and 3 (at +-120 degrees) balance ``N_1`` radially with
    ``N + sqrt(3) t = N_1`` and their cones ``a^2 + t^2 <= N^2 / 4``: the least ``N`` solves
    ``N^2 - 8 N_1 N + 4 N_1^2 + 12 a^2 = 0``, ``N = 4 N_1 - 2 sqrt(3) sqrt(N_1^2 - a^2)``.
    """
    a = 10.0 / 3.0
    N1 = a / k1
    N = 4.0 * N1 - 2.0 * math.sqrt(3.0) * math.sqrt(N1 * N1 - a * a)
    mu = np.array([k1, 0.5, 0.5])
    for g in (cylinder(), Grasp(cylinder().points[None], cylinder().normals[None])):
        r = min_normal_forces(g, WEIGHT, mu)
        assert (np.asarray(r.status) == 'optimal').all()
        np.testing.assert_allclose(np.reshape(r.normal_forces, 3), [N1, N, N], rtol=1e-9)


@pytest.mark.parametrize('objective', OBJECTIVES)
def test_cylinder_force_limit(objective):
    """With ``N_i <= M``, the least friction is ``(10/3) / M``; below it, best effort."""
    g = cylinder()
    res = min_normal_forces(g, WEIGHT, 0.5, max_force=20.0, objective=objective)
    assert res.status == 'optimal'
    assert res.required_mu == pytest.approx(10.0 / 3.0 / 20.0, rel=1e-9)
    # (10/3)/0.5 = 6.67 N needed; allow only 5 N
    res = min_normal_forces(g, WEIGHT, 0.5, max_force=5.0, objective=objective)
    assert res.status == 'infeasible' and res.best_effort
    np.testing.assert_allclose(res.normal_forces, 5.0, rtol=1e-8)
    np.testing.assert_allclose(res.friction_use, (10 / 3) / (0.5 * 5.0), rtol=1e-8)
    assert (res.slip_margin < 0).all()
    assert res.required_mu == pytest.approx(10.0 / 3.0 / 5.0, rel=1e-9)


@pytest.mark.parametrize('mu, s', [(0.8, 1.5), (1.0, 1.0)])
def test_antipodal_plus_one(mu, s):
    """
    Weight on the pinch axis: the pinch holds it, finger 3 is idle.

    Finger 3's friction along z would make a moment about the x axis that nothing else
    can balance (fingers 1, 2 act at points of that axis), and its normal force must be
    balanced by friction at 1 and 2: so the least squeeze leaves it idle, ``N_3 = 0`` and
    ``F_3 = 0``, and by the mirror symmetry ``x -> -x`` fingers 1 and 2 share the weight:
    ``N_1 = N_2 = (W / 2) / k`` with ``k = mu / s``. The same for ``max`` (finger 3 does
    not set the maximum; the least total breaks the tie).

    """
    g = antipodal_plus_one()
    k = mu / s
    for objective in ('sum', 'max'):
        res = min_normal_forces(g, WEIGHT, mu, safety_factor=s, objective=objective)
        assert res.status == 'optimal'
        np.testing.assert_allclose(res.normal_forces, [5 / k, 5 / k, 0.0], atol=1e-8)
        np.testing.assert_allclose(res.friction_wrenches[2], 0.0, atol=1e-8)
        np.testing.assert_allclose(res.friction_use, [1 / s, 1 / s, 0.0], atol=1e-8)
        check_solution(g, WEIGHT, res, mu, s)
        assert res.required_mu == 0.0


def test_antipodal_plus_one_min_force():
    """
    ``N_3 = m``: fingers 1, 2 add ``m/2`` of friction along +y each.

    Then ``|F_1| = |F_2| = sqrt(W^2 + m^2) / 2`` and ``N_1 = N_2 = sqrt(W^2 + m^2)/(2k)``.

    """
    g = antipodal_plus_one()
    mu, s, m = 0.8, 1.5, 2.0
    k = mu / s
    res = min_normal_forces(g, WEIGHT, mu, safety_factor=s, min_force=m)
    n12 = math.hypot(10.0, m) / (2 * k)
    np.testing.assert_allclose(res.normal_forces, [n12, n12, m], rtol=1e-9)
    np.testing.assert_allclose(res.friction_wrenches[0, :3], [0, m / 2, 5.0], atol=1e-9)
    check_solution(g, WEIGHT, res, mu, s, lo=m)


@pytest.mark.parametrize('mu', [0.8, 1.3])
def test_antipodal_plus_one_equal(mu):
    """
    One actuator: finger 3 pushes with ``t`` too, so ``sqrt(W^2/4 + t^2/4) = k t``.

    ``t = W / sqrt(4 k^2 - 1)`` for ``k > 1/2``; with unlimited force the required
    friction is the limit ``t -> inf`` of ``sqrt(W^2 + t^2) / (2 t)``, i.e. 1/2.

    """
    g = antipodal_plus_one()
    res = min_normal_forces(g, WEIGHT, mu, objective='equal')
    t = 10.0 / math.sqrt(4 * mu * mu - 1)
    np.testing.assert_allclose(res.normal_forces, t, rtol=1e-9)
    assert res.required_mu == pytest.approx(0.5, rel=1e-9)
    check_solution(g, WEIGHT, res, mu)
    res = min_normal_forces(g, WEIGHT, mu, objective='equal', max_force=30.0)
    assert res.required_mu == pytest.approx(math.hypot(10.0, 30.0) / 60.0, rel=1e-9)


def test_antipodal_plus_one_equal_infeasible():
    """``mu = 1/2`` is never enough for equal forces; with a limit, the best is the limit."""
    g = antipodal_plus_one()
    res = min_normal_forces(g, WEIGHT, 0.5, objective='equal', max_force=30.0)
    assert res.status == 'infeasible' and res.best_effort
    np.testing.assert_allclose(res.normal_forces, 30.0, rtol=1e-9)
    use = math.hypot(10.0, 30.0) / 2 / (0.5 * 30.0)
    np.testing.assert_allclose(res.friction_use, [use, use, 0.0], rtol=1e-9, atol=1e-12)
    # no limit: the ratio only approaches its infimum as t -> inf, no finite command
    res = min_normal_forces(g, WEIGHT, 0.5, objective='equal')
    assert res.status == 'infeasible' and res.best_effort
    assert np.isnan(res.normal_forces).all()


def test_no_load():
    """Nothing to hold: zero forces (or the minimum force), all fingers idle."""
    g = cylinder()
    res = min_normal_forces(g, np.zeros(6), 0.5)
    assert res.status == 'optimal'
    np.testing.assert_array_equal(res.normal_forces, 0.0)
    np.testing.assert_array_equal(res.slip_margin, 1.0)
    assert res.required_mu == 0.0
    res = min_normal_forces(g, np.zeros(6), 0.5, min_force=1.5)
    np.testing.assert_allclose(res.normal_forces, 1.5, rtol=1e-12)


# ---------------------------------------------------------------- tier 2: properties
def random_case(rng, kind):
    P, n = random_grasp(rng, kind, scale=rng.uniform(0.02, 0.2))
    g = Grasp(P, n)
    P, n = g.points, g.normals
    # a load the grasp can hold well: friction-free contact forces plus a small load
    c = rng.uniform(0.5, 2.0, size=3)
    load = -(c @ g.nu) + rng.normal(size=6) * np.r_[1.0, 1.0, 1.0, 0.05, 0.05, 0.05]
    return P, n, load


@pytest.mark.parametrize('objective', OBJECTIVES)
def test_batch_equals_loop(objective):
    rng = np.random.default_rng(3)
    cases = [random_case(rng, kind) for kind in ('generic', 'parallel', 'infinity') * 10]
    P = np.stack([c[0] for c in cases])
    n = np.stack([c[1] for c in cases])
    load = np.stack([c[2] for c in cases])
    mu = rng.uniform(0.3, 1.5, size=(len(cases), 3))
    hi = np.where(rng.uniform(size=(len(cases), 1)) < 0.3, 4.0, np.inf)
    gb = Grasp(P, n)
    rb = min_normal_forces(gb, load, mu, safety_factor=1.2, min_force=0.05, max_force=hi,
                           objective=objective)
    assert {'optimal', 'infeasible'} >= set(rb.status.tolist())
    assert (rb.status == 'optimal').sum() >= (3 if objective == 'equal' else 10)
    for b in range(len(cases)):
        r1 = min_normal_forces(Grasp(P[b], n[b]), load[b], mu[b], safety_factor=1.2,
                               min_force=0.05, max_force=hi[b], objective=objective)
        assert r1.status == rb.status[b]
        assert r1.best_effort == rb.best_effort[b]
        scale = max(1.0, np.abs(r1.normal_forces).max())
        if r1.status == 'optimal' and objective != 'max':
            np.testing.assert_allclose(rb.normal_forces[b], r1.normal_forces,
                                       atol=1e-7 * scale, rtol=1e-7)
        elif r1.status == 'optimal':    # unique: the largest force (the tie-break may vary)
            np.testing.assert_allclose(rb.normal_forces[b].max(), r1.normal_forces.max(),
                                       rtol=1e-7)
            check_solution(Grasp(P[b], n[b]), load[b], rb, mu[b], 1.2, 0.05, hi[b],
                           member=b)
        else:       # the least-bad forces need not be unique, their worst ratio is
            np.testing.assert_allclose(rb.friction_use[b].max(), r1.friction_use.max(),
                                       rtol=1e-6)
        np.testing.assert_allclose(rb.required_mu[b], r1.required_mu, rtol=1e-6, atol=1e-9)
        if r1.status == 'optimal':
            check_solution(Grasp(P[b], n[b]), load[b], r1, mu[b], 1.2, 0.05, hi[b])


@pytest.mark.parametrize('objective', OBJECTIVES)
def test_more_friction_never_needs_more_force(objective):
    # physics: widening one finger's cone keeps every feasible command feasible; up to
    # MU_MAX the answers agree with that, batch and one grasp alike
    from grasp_friction_node.grip import MU_MAX
    rng = np.random.default_rng(43)
    cases = [random_case(rng, kind) for kind in ('generic', 'parallel', 'infinity') * 4]
    P, n, load = (np.stack([c[k] for c in cases]) for k in range(3))
    value = (lambda N: N.sum(-1)) if objective == 'sum' else (lambda N: N.max(-1))
    prev = None
    for m0 in (0.8, 1e2, MU_MAX):
        mu = np.tile([m0, 0.8, 0.8], (len(cases), 1))
        rb = min_normal_forces(Grasp(P, n), load, mu, max_force=50.0, objective=objective)
        ok = rb.status == 'optimal'
        v = np.where(ok, value(rb.normal_forces), np.inf)
        if prev is not None:
            assert (ok | ~prev[0]).all()                # nothing held before is lost
            assert (v <= prev[1] * (1 + 1e-9)).all()
        for b in range(0, len(cases), 3):
            r1 = min_normal_forces(Grasp(P[b], n[b]), load[b], mu[b], max_force=50.0,
                                   objective=objective)
            assert r1.status == rb.status[b]
            if ok[b]:
                np.testing.assert_allclose(value(r1.normal_forces), v[b], rtol=1e-7)
        prev = ok, v
    assert prev[0].sum() >= 3


def test_friction_use_of_a_finger_beside_one_with_huge_mu():
    # (the idle test compared mu_i N_i: one finger's huge capacity hid the others, whose
    # use read 0 and margin 1 on the verge of slipping; it compares forces now)
    from grasp_friction_node.grip import _use, _use_floats
    fn, N, mu = np.array([1e-3, 2.0, 2.5]), np.array([1.0, 4.0, 5.0]), np.array([1e12, 0.5, 0.5])
    want = fn / (mu * N)
    np.testing.assert_allclose(_use(fn, mu * N, N), want, rtol=1e-15)
    np.testing.assert_allclose(_use_floats(fn.tolist(), (mu * N).tolist(), N.tolist()), want,
                               rtol=1e-15)
    # a finger with no force and no friction is idle, whatever the others
    fn0, N0 = np.array([1e-13, 2.0, 2.5]), np.array([1e-12, 4.0, 5.0])
    assert _use(fn0, mu * N0, N0)[0] == 0.0
    assert _use_floats(fn0.tolist(), (mu * N0).tolist(), N0.tolist())[0] == 0.0
    g = cylinder()
    r = min_normal_forces(g, WEIGHT, [MU := 1e3, 0.5, 0.5])
    F = np.linalg.norm(r.friction_wrenches[:, :3], axis=1)
    np.testing.assert_allclose(r.friction_use, F / (np.array([MU, 0.5, 0.5]) * r.normal_forces),
                               rtol=1e-12, atol=1e-15)


# A grasp whose least worst ratio (3.576...) lies at an unbounded squeeze with finger 2
# near its apex: the s = 0 certificate does not settle it, and the ratio iteration creeps
# (~1e-8 per step); since session 14 the apex closed form (_plane) does, exactly.
CREEP_P = [[-0.014817359110160168, -0.0475093753545048, 0.004827537925829955],
           [0.0038686913389018706, -0.04355626283652555, -0.024246343952023144],
           [-0.0037815148302171725, -0.04958925317255673, -0.005158111609583461]]
CREEP_N = [[0.3145048515368794, 0.9066630060339703, -0.2811563476950333],
           [0.11590158421079906, 0.8885527236757056, 0.4438928699876945],
           [-0.19174408261637146, 0.97863450492306, -0.0742207016647211]]
CREEP_LOAD = [-0.557333740297493, -3.418572343174938, 0.6131704400600992,
              0.0009515688850961421, -0.0002411834433815119, 0.005407403389300486]


def test_batch_members_at_an_unbounded_squeeze_report_the_infimum():
    # such members stopped once a step gained less than UNBOUNDED_GAIN (1e-7) of their
    # ratio (since session 11; it had been RATIO_GAIN, 1e-9, and on a large batch a few
    # dozen went on one by one, 10-45 ms each), batch and one grasp 3e-7 apart; the closed
    # form now gives both the infimum to rounding, with no finite command
    from grasp_friction_node import _socp
    assert _socp.UNBOUNDED_GAIN == 1e-7
    rng = np.random.default_rng(44)
    B = 40
    load = np.array(CREEP_LOAD) * (1.0 + 0.01 * rng.normal(size=(B, 1)))
    g = Grasp(np.broadcast_to(CREEP_P, (B, 3, 3)), np.broadcast_to(CREEP_N, (B, 3, 3)))
    r = min_normal_forces(g, load, 1.2)
    assert (r.status == 'infeasible').all() and r.best_effort.all()
    assert np.isnan(r.normal_forces).all() and np.isnan(r.friction_use).all()
    for b in range(0, B, 8):
        r1 = min_normal_forces(Grasp(CREEP_P, CREEP_N), load[b], 1.2)
        assert r1.status == 'infeasible' and np.isnan(r1.normal_forces).all()
        np.testing.assert_allclose(r.required_mu[b], r1.required_mu, rtol=1e-12)
    # the infimum: no finite squeeze does better (along the least-bad direction, far out)
    y = np.array([0.563, 0.0, 0.437]) + [0.0, 2e-5, 0.0]
    for t in (1e3, 1e5):
        use = min_normal_forces(Grasp(CREEP_P, CREEP_N), load[0], 1.2, min_force=t * y,
                                max_force=t * y * (1 + 1e-12) + 1e-9).friction_use
        assert use.max() * 1.2 >= r.required_mu[0] * (1 - 1e-7)


def test_warm_max_keeps_to_the_least_total():
    # (a review's find: on the demo's motion a warm 'max' second stage was certified with
    # dependent rows, inf multipliers whose stationarity residual inf - inf is NaN, which
    # the certificate let pass: 10 % above the least total; its tests now fail on NaN)
    from grasp_friction_node.scenario import generate
    sc = generate(duration=1.0, rate=200.0, contacts_rate=25.0, seed=3, tilt_deg=20.0,
                  shake_accel=3.0)
    g = Grasp(sc.points, sc.normals)
    prev, worst = None, 0.0
    for w in sc.wrenches:
        cold = min_normal_forces(g, w, 0.5, max_force=100.0, objective='max')
        warm = min_normal_forces(g, w, 0.5, max_force=100.0, objective='max', warm_start=prev)
        prev = warm.warm_start
        assert cold.status == warm.status == 'optimal'
        np.testing.assert_allclose(warm.normal_forces.max(), cold.normal_forces.max(),
                                   rtol=1e-8)
        worst = max(worst, abs(warm.normal_forces.sum() / cold.normal_forces.sum() - 1))
    assert worst < 1e-3         # (the second stage's known tie-break family: ~1e-4)


def test_optimal_batch_leaves_unsettled_max_members_unsolved():
    # a 'max' member whose second stage the batch does not settle goes one by one in
    # min_normal_forces; optimal_batch had returned its first stage's point as 'optimal',
    # 4.6 % above the least total
    from grasp_friction_node.grip import optimal_batch
    from grasp_friction_node.scenario import generate
    sc = generate(duration=1.0, rate=200.0, contacts_rate=25.0, seed=3, tilt_deg=20.0,
                  shake_accel=3.0)
    B = len(sc.wrenches)
    gb = Grasp(np.broadcast_to(sc.points, (B, 3, 3)), np.broadcast_to(sc.normals, (B, 3, 3)))
    full = min_normal_forces(gb, sc.wrenches, 0.5, max_force=100.0, objective='max')
    part = optimal_batch(gb, sc.wrenches, 0.5, max_force=100.0, objective='max')
    assert set(part.status.tolist()) <= {'optimal', 'unsolved'}
    solved = part.status == 'optimal'
    assert 0 < solved.sum() and 0 < (~solved).sum()       # (here 26 and 174 of 200)
    np.testing.assert_allclose(part.normal_forces[solved], full.normal_forces[solved],
                               rtol=0, atol=1e-9)
    assert np.isnan(part.normal_forces[~solved]).all()


@pytest.mark.parametrize('objective', ['sum', 'max'])
def test_batch_best_efforts_stay_within_a_tight_limit(objective):
    # (a limit far below the load's scale: the batch's best efforts had passed it by up to
    # 1e-6 of itself, one grasp's are clipped; a review's find)
    rng = np.random.default_rng(41)
    cases = [random_case(rng, kind) for kind in ('generic', 'parallel', 'infinity') * 8]
    P, n, load = (np.stack([c[k] for c in cases]) for k in range(3))
    hi = np.array([1e-3, 1e-2, 0.3])[np.arange(len(cases)) % 3]
    rb = min_normal_forces(Grasp(P, n), load, 0.5, max_force=hi[:, None], objective=objective)
    assert rb.best_effort.sum() >= len(cases) // 2
    N = rb.normal_forces
    assert (N <= hi[:, None]).all() and (N >= 0.0).all()
    for b in np.flatnonzero(rb.best_effort):
        r1 = min_normal_forces(Grasp(P[b], n[b]), load[b], 0.5, max_force=hi[b],
                               objective=objective)
        np.testing.assert_allclose(rb.friction_use[b].max(), r1.friction_use.max(), rtol=1e-6)


def test_batched_walk_is_certified_and_equals_one_grasp(monkeypatch):
    """
    The batch's cold path (``_batch_sum``) decides most members, each one exactly.

    On 600 grasps of the three kinds without force limits: at least 90 % of the feasible
    members are certified there, every one of those passes the one-grasp certificate
    (``_walk.certify``, in floats) on the same faces, and its forces equal the one-grasp
    answer to 1e-9 of their scale (the certificate's tolerance: a flat edge pins its lowest
    point less tightly than its total, which agrees to 1e-10: both stop
    at residuals near 1e-12). Some of them (20 here) are settled only by the interior
    point's second, longer run; without it they are not certified at all.
    """
    from grasp_friction_node import _batch_sum, _socp, _walk
    rng = np.random.default_rng(21)
    cases = [random_case(rng, kind) for kind in ('generic', 'parallel', 'infinity') * 200]
    g = Grasp(np.stack([c[0] for c in cases]), np.stack([c[1] for c in cases]))
    load = np.stack([c[2] for c in cases])
    mu = rng.uniform(0.4, 1.5, size=len(cases))
    gl, Gl = g.friction_affine(load)
    F0 = np.linalg.norm(gl, axis=-1).max(axis=-1)
    gs = gl / F0[:, None, None]
    B = len(cases)
    cones = _socp.Cones([[gs[:, i, a] for a in range(2)] for i in range(3)],
                        [[[Gl[:, i, a, j] for j in range(3)] for a in range(2)]
                         for i in range(3)], [mu, mu, mu], [np.zeros(B)] * 3,
                        [np.full(B, np.inf)] * 3)
    x, ok, codes, _ = _socp._fast_batch(cones)
    res = min_normal_forces(g, load, mu[:, None])
    feasible = res.status == 'optimal'
    assert ok.sum() >= 0.9 * feasible.sum() and feasible.sum() >= 400
    assert not (ok & ~feasible).any()
    # the second run repeats the first: what the first leaves, it leaves
    monkeypatch.setattr(_batch_sum, 'RETRY_IPM_STEPS', _batch_sum.IPM_STEPS)
    short = _socp._fast_batch(cones)[1]
    assert not (short & ~ok).any() and (ok & ~short).sum() >= 10
    for b in np.flatnonzero(ok):
        S = _batch_sum.PATTERNS[list(_socp._FAST_CODES).index(codes[b])]
        gf, Gf = gs[b].ravel().tolist(), Gl[b].ravel().tolist()
        N = [x[0][b], x[1][b], x[2][b]]
        assert _walk.certify(gf, Gf, [mu[b]] * 3, [0.0] * 3, [math.inf] * 3, S, N) \
            is not None
        r1 = min_normal_forces(Grasp(*cases[b][:2]), load[b], float(mu[b]))
        scale = np.abs(r1.normal_forces).max()
        np.testing.assert_allclose(np.array(N) * F0[b], r1.normal_forces, rtol=0,
                                   atol=1e-9 * scale)
        assert sum(N) * F0[b] == pytest.approx(r1.normal_forces.sum(), rel=1e-12)


@pytest.mark.parametrize('objective', OBJECTIVES)
def test_warm_equals_cold(objective):
    """A slowly varying load: every warm-started answer equals the cold one."""
    rng = np.random.default_rng(5)
    P, n, load = random_case(rng, 'generic')
    g = Grasp(P, n)
    warm = None
    drift = rng.normal(size=6) * np.r_[1.0, 1.0, 1.0, 0.05, 0.05, 0.05] * 0.02
    seen = 0
    last = None
    for step in range(40):
        ld = load + step * drift
        cold = min_normal_forces(g, ld, MU_WARM, min_force=0.1, objective=objective)
        hot = min_normal_forces(g, ld, MU_WARM, min_force=0.1, objective=objective,
                                warm_start=warm)
        warm = hot.warm_start
        assert hot.status == cold.status
        seen += cold.status == 'optimal'
        scale = max(1.0, np.abs(cold.normal_forces).max())
        if objective == 'max' or cold.status != 'optimal':
            # 'max' pins the largest force; a best effort pins the worst ratio
            np.testing.assert_allclose(hot.normal_forces.max(), cold.normal_forces.max(),
                                       atol=1e-8 * scale)
            np.testing.assert_allclose(hot.friction_use.max(), cold.friction_use.max(),
                                       rtol=1e-7)
        else:
            np.testing.assert_allclose(hot.normal_forces, cold.normal_forces,
                                       atol=1e-8 * scale)
        np.testing.assert_allclose(hot.required_mu, cold.required_mu, rtol=1e-7, atol=1e-10)
        # the load drifts slowly, so does the friction it needs (a diverged Newton run once
        # certified a required mu of 6e6 here, cold and warm alike)
        if last is not None:
            np.testing.assert_allclose(cold.required_mu, last, rtol=0.05, atol=1e-6)
        last = cold.required_mu
    assert seen >= 10


MU_WARM = 1.5


def test_warm_edge_converges_quadratically_to_the_cold_answer():
    """
    The warm edge's square system (two faces and ``h = (grad phi_a x grad phi_b) . 1``).

    From a start 0.1 % off the cold answer (no prediction: the error after one step of a
    drifting load), Newton on it lands on that answer to rounding in three evaluations,
    at most four: quadratic convergence, which a wrong ``grad h`` loses.
    """
    from grasp_friction_node import _walk
    rng = np.random.default_rng(31)
    its = []
    for _ in range(40):
        P, n, load = random_case(rng, 'generic')
        g = Grasp(P, n)
        r = min_normal_forces(g, load, MU_WARM)
        S = _FAST_WARM.get(r.warm_start.main[0]) if r.warm_start.main else None
        if S is None or len(S) != 2:
            continue
        A, Gf = g._tangent_affine()[:2]
        gf = [float(sum(A[6 * row + c] * load[c] for c in range(6))) for row in range(6)]
        k = [MU_WARM] * 3
        N = r.normal_forces
        start = N * (1.0 + 1e-3 * rng.uniform(-1, 1, size=3))
        out = _walk.edge_warm(gf, Gf, k, [0.0] * 3, [math.inf] * 3, S, start.tolist(),
                              float(np.abs(gf).max()))
        assert out is not None
        its.append(out[2])
        np.testing.assert_allclose(out[0], N, rtol=1e-13, atol=1e-14 * N.max())
    assert len(its) >= 15 and max(its) <= 4 and np.median(its) <= 3


def test_warm_prediction_saves_a_newton_evaluation():
    """
    The 1 kHz path: the token's step data predict the next vertex or edge to first order.

    On chains of a load drifting 0.1 % per call in a fixed random direction, warm answers
    equal cold ones to 1e-9 and most take two Newton evaluations (the predicted point, then
    the last check), one fewer on average than the same calls with the prediction removed
    from the token (three or more). An unchanged load takes one. A token from another
    grasp, or with another mu, still gives the cold answer.
    """
    rng = np.random.default_rng(21)
    predicted = []
    plain = []
    faces = set()
    tokens = []
    for _ in range(12):
        P, n, load = random_case(rng, 'generic')
        g = Grasp(P, n)
        # a drift that is not a scaling of the load: along a scaling the forces are
        # linear (the problem is homogeneous) and the prediction exact
        drift = 1e-3 * np.abs(load).max() * rng.normal(size=6) * np.r_[1, 1, 1, .05, .05, .05]
        r = min_normal_forces(g, load, MU_WARM)
        prev = r.warm_start
        if prev.main is None or prev.main[0] not in _FAST_WARM:
            continue
        faces.add(len(prev.main[0]))
        tokens.append((g, load, prev))
        for step in range(1, 15):
            ld = load + step * drift
            hot = min_normal_forces(g, ld, MU_WARM, warm_start=prev)
            cold = min_normal_forces(g, ld, MU_WARM)
            np.testing.assert_allclose(hot.normal_forces, cold.normal_forces, rtol=1e-9,
                                       atol=1e-12)
            if prev.sens is not None and hot.warm_start.main[0] == prev.main[0]:
                predicted.append(hot.iterations)
                bare = _Warm((), 'sum', prev.main, prev.ratio)      # no step data
                plain.append(min_normal_forces(g, ld, MU_WARM, warm_start=bare).iterations)
            prev = hot.warm_start
    assert faces == {2, 3}                  # vertex and edge optima both seen
    predicted, plain = np.array(predicted), np.array(plain)
    assert len(predicted) >= 100
    assert np.mean(predicted <= 2) >= 0.6 and np.mean(plain <= 2) <= 0.05
    assert np.mean(plain - predicted) >= 0.8
    # an unchanged load (an object held still): the start passes at once, one evaluation
    for g, load, tok in tokens:
        same = min_normal_forces(g, load, MU_WARM, warm_start=tok)
        assert same.iterations == 1
        np.testing.assert_allclose(same.normal_forces, min_normal_forces(g, load, MU_WARM)
                                   .normal_forces, rtol=1e-12, atol=1e-15)
    # tokens that do not fit: another grasp's (same shape), another mu
    for (g, load, _), (_, _, other) in zip(tokens, tokens[1:] + tokens[:1]):
        for mu, tok in ((MU_WARM, other), (0.8, other)):
            hot = min_normal_forces(g, load, mu, warm_start=tok)
            cold = min_normal_forces(g, load, mu)
            assert hot.status == cold.status
            np.testing.assert_allclose(hot.normal_forces, cold.normal_forces, rtol=1e-8,
                                       atol=1e-12)


def test_interior_point_probes_settle_early(monkeypatch):
    """
    Cold loads the walk leaves to the interior point: its probes end most of them early.

    After 4, 6 and 8 iterations the guessed active set is polished by Newton and
    certified; with the probes off the iterates run to convergence first. Both give the
    same certified optimum (to rounding: the probe's Newton must converge, not just pass
    the certificate), and the probes save at least a fifth of the iterations.
    """
    from grasp_friction_node import _ipm3, _socp
    left = []
    solve = _socp.solve_scalar

    def spy(cones, kind, **kw):
        if kind == _socp.SUM and kw.get('walk') is False and kw.get('warm') is None:
            left.append(cones)
        return solve(cones, kind, **kw)

    monkeypatch.setattr(_socp, 'solve_scalar', spy)
    rng = np.random.default_rng(31)
    for kind in ('generic', 'parallel', 'infinity') * 100:
        P, n, load = random_case(rng, kind)
        min_normal_forces(Grasp(P, n), load * rng.uniform(0.5, 3.0), rng.uniform(0.4, 1.0))
    monkeypatch.setattr(_socp, 'solve_scalar', solve)
    runs = []
    ipm = _ipm3.solve

    def count(*a, **kw):
        out = ipm(*a, **kw)
        runs[-1].append((out[5], out[6]))
        return out

    monkeypatch.setattr(_ipm3, 'solve', count)
    answers = {}
    for probes in ((), _ipm3.PROBE_AT):
        monkeypatch.setattr(_ipm3, 'PROBE_AT', probes)
        runs.append([])
        answers[probes] = [solve(c, _socp.SUM, walk=False) for c in left]
    plain, probed = answers[()], answers[_ipm3.PROBE_AT]
    feasible = [j for j, a in enumerate(plain) if a[0] is not None]
    assert len(feasible) >= 40
    for a, b in zip(plain, probed):
        assert (a[0] is None) == (b[0] is None)
        if a[0] is not None:
            assert a[1] is not None and b[1] is not None            # both certified
            np.testing.assert_allclose(b[0], a[0], rtol=1e-13, atol=1e-15)
    its = [np.array([r[1] for r in runs[k]])[feasible] for k in (0, 1)]
    status = np.array([r[0] for r in runs[1]])[feasible]
    assert np.mean(status == 2.0) >= 0.5                            # settled by a probe
    assert its[1].sum() <= 0.8 * its[0].sum()


def test_warm_start_batch():
    rng = np.random.default_rng(8)
    cases = [random_case(rng, 'generic') for _ in range(20)]
    g = Grasp(np.stack([c[0] for c in cases]), np.stack([c[1] for c in cases]))
    load = np.stack([c[2] for c in cases])
    r0 = min_normal_forces(g, load, 0.9)
    r1 = min_normal_forces(g, load * 1.01, 0.9, warm_start=r0.warm_start)
    r2 = min_normal_forces(g, load * 1.01, 0.9)
    np.testing.assert_array_equal(r1.status, r2.status)
    np.testing.assert_allclose(r1.normal_forces, r2.normal_forces, rtol=1e-8, atol=1e-9)
    # a token from another grasp shape or objective is ignored, not an error
    r3 = min_normal_forces(cylinder(), WEIGHT, 0.5, warm_start=r0.warm_start)
    assert r3.status == 'optimal'


def test_friction_wrenches_match_decomposition():
    """The result's wrenches are the decomposition's ``friction_wrenches`` at ``N``."""
    rng = np.random.default_rng(9)
    for kind in ('generic', 'parallel', 'infinity'):
        P, n, load = random_case(rng, kind)
        g = Grasp(P, n)
        res = min_normal_forces(g, load, 1.0, max_force=50.0)
        np.testing.assert_allclose(res.friction_wrenches,
                                   g.friction_wrenches(load, res.normal_forces),
                                   atol=1e-10 * max(1.0, np.abs(load).max()))


@settings(deadline=None, max_examples=30)
@given(seed=st.integers(0, 2**31), kind=st.sampled_from(['generic', 'parallel', 'infinity']),
       objective=st.sampled_from(OBJECTIVES))
def test_rigid_motion_invariance(seed, kind, objective):
    """Moving the grasp and the load rigidly leaves every force magnitude unchanged."""
    rng = np.random.default_rng(seed)
    P, n, load = random_case(rng, kind)
    R = rotation(rng)
    d = rng.normal(size=3) * 0.1
    P2, n2 = P @ R.T + d, n @ R.T
    f2 = R @ load[:3]
    load2 = np.r_[f2, R @ load[3:] + np.cross(d, f2)]
    r1 = min_normal_forces(Grasp(P, n), load, 0.7, max_force=60.0, objective=objective)
    r2 = min_normal_forces(Grasp(P2, n2), load2, 0.7, max_force=60.0, objective=objective)
    assert r1.status == r2.status
    if np.isfinite(r1.normal_forces).all():
        scale = max(1.0, np.abs(r1.normal_forces).max())
        assert_same_forces(r2.normal_forces, r1.normal_forces, objective, 1e-7 * scale)
    assert r2.required_mu == pytest.approx(r1.required_mu, rel=1e-6, abs=1e-9)


def assert_same_forces(N2, N1, objective, atol):
    """
    Two solutions of the same problem agree to ``atol``.

    For ``'max'`` only the largest force (the objective) is held to ``atol``; the forces,
    the second stage's least total, to ``1e-3`` relative: where the first stage is not
    certified the second stage's set is thin and its answer moves like the square root of
    the first stage's error (docs/grip.md, "Known issues").
    """
    if objective == 'max':
        assert N2.max() == pytest.approx(N1.max(), abs=atol)
        np.testing.assert_allclose(N2, N1, atol=1e-3 * np.abs(N1).max())
    else:
        np.testing.assert_allclose(N2, N1, atol=atol)


def test_batch_max_second_stage_equals_one_grasp():
    """
    ``'max'`` in a batch: the least total among the least largest, as for one grasp.

    Where both of the batch's second-stage tries fail, the member goes one by one. Before,
    it kept the first stage's point: 18 of these 66 optimal members had a total up to 21 %
    above the one-grasp (and Clarabel's) least total. The second stage is thin, so totals
    are compared to 1e-3 (docs/grip.md, "Known issues"), the largest force to 1e-7.
    """
    rng = np.random.default_rng(4)
    cases = [random_case(rng, ('generic', 'parallel', 'infinity')[i % 3]) for i in range(100)]
    rng.uniform()
    mu = rng.uniform(0.3, 1.5, size=(100, 3))
    P, n = np.stack([c[0] for c in cases]), np.stack([c[1] for c in cases])
    load = np.stack([c[2] for c in cases])
    rb = min_normal_forces(Grasp(P, n), load, mu, safety_factor=1.2, objective='max')
    checked = 0
    for b in range(100):
        r1 = min_normal_forces(Grasp(P[b], n[b]), load[b], mu[b], safety_factor=1.2,
                               objective='max')
        assert r1.status == rb.status[b]
        if r1.status != 'optimal':
            continue
        checked += 1
        assert rb.normal_forces[b].max() == pytest.approx(r1.normal_forces.max(), rel=1e-7)
        assert rb.normal_forces[b].sum() == pytest.approx(r1.normal_forces.sum(), rel=1e-3)
    assert checked >= 50


def test_best_effort_at_zero_load_is_the_least_squeeze():
    """
    With no load the friction ratios do not change when all forces are scaled.

    The least-bad forces then form a ray, and the best effort is its least total: the point
    where a lower force limit binds. Before, a batch and a loop of single calls returned
    different points of the ray (totals up to 30 times apart on these members).
    """
    rng = np.random.default_rng(9)
    cases = [random_case(rng, ('generic', 'parallel', 'infinity')[i % 3]) for i in range(24)]
    P, n = np.stack([c[0] for c in cases]), np.stack([c[1] for c in cases])
    zero = np.zeros((24, 6))
    rb = min_normal_forces(Grasp(P, n), zero, 0.9, min_force=0.5)
    checked = 0
    for b in range(24):
        r1 = min_normal_forces(Grasp(P[b], n[b]), zero[b], 0.9, min_force=0.5)
        assert r1.status == rb.status[b]
        if r1.status != 'infeasible':
            continue
        assert r1.best_effort and rb.best_effort[b]
        assert np.isfinite(r1.normal_forces).all() == np.isfinite(rb.normal_forces[b]).all()
        if not np.isfinite(r1.normal_forces).all():
            continue        # reported at an unbounded squeeze (docs/grip.md, "Known issues")
        np.testing.assert_allclose(rb.friction_use[b].max(), r1.friction_use.max(), rtol=1e-9)
        np.testing.assert_allclose(rb.normal_forces[b], r1.normal_forces, rtol=1e-5)
        # the least squeeze: a lower limit binds
        assert r1.normal_forces.min() == pytest.approx(0.5, rel=1e-6)
        checked += 1
    assert checked >= 3


def test_uncertified_interior_point_answer_is_walked_to_the_optimum():
    """
    An interior-point answer that no guessed active set certifies is walked to the optimum.

    Here the cold walk fails and the guessed set does not certify; the walk from the
    interior point's answer does: the optimum is the edge of fingers 2 and 3 (the batch
    certifies it too). Before, the plain interior-point answer came back, 4e-7 above the
    least total and 5e-5 off in the forces.
    """
    P = np.array([[0.00118853384773788, -0.14452115421184367, 0.20379156158611714],
                  [0.4340351126755974, -0.00394590522783275, 0.23817306295556043],
                  [-0.02348377260236256, 0.23191638817781238, -0.03550889457988751]])
    n = np.array([[-0.24865027579825397, 0.3805832532201983, 0.8906904219277215],
                  [0.1203711041903833, 0.68770283577174, 0.7159438573990946],
                  [-0.5466649970593959, -0.01535979014122586, 0.8372105218144765]])
    load = np.array([0.8623974243561581, -1.605834389829698, -3.45641989114836,
                     0.29059001917578753, 0.2741983496573838, -0.2931842563943846])
    mu = np.array([0.5881469771521581, 0.6849855802009162, 1.3744732144232208])
    r1 = min_normal_forces(Grasp(P, n), load, mu, safety_factor=1.2)
    rb = min_normal_forces(Grasp(P[None], n[None]), load[None], mu[None], safety_factor=1.2)
    assert r1.status == rb.status[0] == 'optimal'
    assert r1.warm_start.main is not None      # certified (an active set was found)
    np.testing.assert_allclose(r1.normal_forces, rb.normal_forces[0], rtol=1e-12)
    check_solution(Grasp(P, n), load, r1, mu, 1.2)
    # fingers 2 and 3 on their cones, finger 1 with friction to spare
    np.testing.assert_allclose(r1.slip_margin[1:], 1.0 - 1.0 / 1.2, atol=1e-12)
    assert r1.slip_margin[0] > 1.0 - 1.0 / 1.2 + 1e-3


def test_dependent_rows_do_not_certify():
    """
    Rows that are linearly dependent give no multipliers, so no certificate.

    On this grasp finger 3's friction depends on its own force alone where the least
    largest force is reached, so its face gradient lies along ``e_3``, parallel to the
    second stage's limit ``N_3 <= t``. Cramer's rule then returned multipliers of 1e16 (of
    either sign) and the ``'max'`` second stage was certified at a point whose total is 11 %
    above the least one, for the load times 325 but not for the load itself.
    """
    from grasp_friction_node import _walk
    assert _walk.vertex_multipliers([[0.13, 0.10, -0.24], [-5.6e-17, -5.6e-17, -0.041],
                                     [0.0, 0.0, 1.0]]) is None
    assert _walk.vertex_multipliers([[0.13, 0.10, -0.24], [0.02, -0.03, -0.041],
                                     [0.0, 0.0, 1.0]]) is not None
    rng = np.random.default_rng(196838)
    P, n, load = random_case(rng, 'generic')
    g = Grasp(P, n)
    r1 = min_normal_forces(g, load, 0.9, objective='max')
    r2 = min_normal_forces(g, 325.0 * load, 0.9, objective='max')
    assert r1.status == r2.status == 'optimal'
    assert r2.normal_forces.max() / 325.0 == pytest.approx(r1.normal_forces.max(), rel=1e-9)
    # the second stage is thin (docs/grip.md): its total to 1e-5, not 11 %
    assert r2.normal_forces.sum() / 325.0 == pytest.approx(r1.normal_forces.sum(), rel=1e-5)


@settings(deadline=None, max_examples=30)
@given(seed=st.integers(0, 2**31), factor=st.floats(1e-3, 1e3),
       objective=st.sampled_from(OBJECTIVES))
def test_load_scaling(seed, factor, objective):
    """Without force limits the problem is homogeneous: ``N(a load) = a N(load)``."""
    rng = np.random.default_rng(seed)
    P, n, load = random_case(rng, 'generic')
    g = Grasp(P, n)
    r1 = min_normal_forces(g, load, 0.9, objective=objective)
    r2 = min_normal_forces(g, factor * load, 0.9, objective=objective)
    assert r1.status == r2.status
    if r1.status == 'optimal':
        scale = np.abs(r1.normal_forces).max()
        assert_same_forces(r2.normal_forces / factor, r1.normal_forces, objective,
                           1e-8 * scale)
    assert r2.required_mu == pytest.approx(r1.required_mu, rel=1e-6, abs=1e-9)


def test_safety_factor_is_mu_over_s():
    """Only ``mu / s`` matters for the forces; ``friction_use`` is w.r.t. ``mu``."""
    rng = np.random.default_rng(12)
    P, n, load = random_case(rng, 'generic')
    g = Grasp(P, n)
    a = min_normal_forces(g, load, 1.2, safety_factor=2.0)
    b = min_normal_forces(g, load, 0.6)
    np.testing.assert_allclose(a.normal_forces, b.normal_forces, rtol=1e-9)
    np.testing.assert_allclose(a.friction_use, b.friction_use / 2.0, rtol=1e-9)
    assert a.required_mu == pytest.approx(b.required_mu, rel=1e-9)


def test_required_mu_is_the_feasibility_threshold():
    """Feasible just above ``required_mu * s``, infeasible just below (common mu)."""
    rng = np.random.default_rng(13)
    checked = 0
    for _ in range(12):
        P, n, load = random_case(rng, 'generic')
        g = Grasp(P, n)
        r = min_normal_forces(g, load, 1.0, max_force=10.0)
        mu_c = r.required_mu
        if not 1e-3 < mu_c < 50:
            continue
        checked += 1
        tol = 1e-5
        assert min_normal_forces(g, load, mu_c * 1.3 * (1 + tol), safety_factor=1.3,
                                 max_force=10.0).status == 'optimal'
        low = min_normal_forces(g, load, mu_c * (1 - tol), max_force=10.0)
        assert low.status == 'infeasible'
        # at the threshold the best effort uses all the friction at the worst finger
        assert low.friction_use.max() == pytest.approx(1 / (1 - tol), rel=1e-6)
    assert checked >= 5


def test_batch_status_per_member_and_invalid():
    """A bad member gets 'invalid' and NaN; the others are solved."""
    g0 = cylinder()
    P = np.stack([g0.points] * 3)
    n = np.stack([g0.normals] * 3)
    n[1] = 0.0                                                # a zero normal
    res = min_normal_forces(Grasp(P, n), WEIGHT, [[0.5] * 3, [0.5] * 3, [0.05] * 3],
                            max_force=50.0)
    assert res.status.tolist() == ['optimal', 'invalid', 'infeasible']
    assert np.isnan(res.normal_forces[1]).all()
    assert res.best_effort.tolist() == [False, False, True]
    np.testing.assert_allclose(res.normal_forces[2], 50.0, rtol=1e-9)
    assert res.normal_forces.shape == (3, 3)
    assert res.friction_wrenches.shape == (3, 3, 6)
    assert res.required_mu.shape == (3,)


def test_optimal_batch_leaves_the_rest_unsolved():
    """``optimal_batch``: the optimal members as the full batch, the rest NaN, unsolved."""
    from grasp_friction_node.grip import optimal_batch, UNSOLVED
    rng = np.random.default_rng(11)
    cases = infeasible_cases(rng, 5)
    g0 = cylinder()
    P = np.stack([c[0].points for c in cases] + [g0.points] * 3)
    n = np.stack([c[0].normals for c in cases] + [g0.normals] * 3)
    n[-1] = 0.0                                               # a zero normal
    load = np.stack([c[1] for c in cases] + [WEIGHT] * 3)
    kw = {'max_force': np.stack([[c[3]] * 3 for c in cases] + [[50.0] * 3] * 3)}
    full = min_normal_forces(Grasp(P, n), load, 0.5, **kw)
    part = optimal_batch(Grasp(P, n), load, 0.5, **kw)
    opt = full.status == 'optimal'
    assert opt.sum() >= 2 and (full.status == 'infeasible').sum() >= 5
    np.testing.assert_array_equal(part.normal_forces[opt], full.normal_forces[opt])
    assert part.status[-1] == 'invalid'
    rest = ~opt & (full.status != 'invalid')
    assert (part.status[rest] == UNSOLVED).all()
    assert np.isnan(part.normal_forces[rest]).all()
    with pytest.raises(GraspError, match='grasp must be a batch'):
        optimal_batch(g0, WEIGHT, 0.5)
    with pytest.raises(GraspError, match='safety_factor'):
        optimal_batch(Grasp(P, n), load, 0.5, safety_factor=0.5)


def test_batch_shapes_broadcast():
    g0 = cylinder()
    P = np.broadcast_to(g0.points, (2, 2, 3, 3))
    res = min_normal_forces(Grasp(P, -P), WEIGHT, [0.5, 0.6, 0.7], min_force=[[1.0], [0.0]])
    assert res.normal_forces.shape == (2, 2, 3)
    assert res.status.shape == (2, 2)
    assert (res.status == 'optimal').all()


def test_feasibility_tolerance_is_small():
    assert 0 < FEASIBILITY_TOLERANCE <= 1e-6


# ---------------------------------------------------------------- tier 3: failures
@pytest.mark.parametrize('kwargs, match', [
    ({'mu': 0.0}, '`mu`'),
    ({'mu': -0.5}, '`mu`'),
    ({'mu': math.nan}, '`mu`'),
    ({'mu': math.inf}, '`mu`'),
    ({'mu': [0.5, 0.5]}, '`mu`'),
    ({'mu': 'abc'}, '`mu`'),
    ({'safety_factor': 0.9}, '`safety_factor`'),
    ({'safety_factor': math.nan}, '`safety_factor`'),
    ({'safety_factor': math.inf}, '`safety_factor`'),
    ({'safety_factor': 'x'}, '`safety_factor`'),
    ({'min_force': -1.0}, '`min_force`'),
    ({'min_force': math.nan}, '`min_force`'),
    ({'min_force': math.inf}, '`min_force`'),
    ({'max_force': 0.0}, '`max_force`'),
    ({'max_force': math.nan}, '`max_force`'),
    ({'max_force': [1.0, 2.0]}, '`max_force`'),
    ({'min_force': 2.0, 'max_force': 1.0}, '`min_force` must not exceed `max_force`'),
    # per-finger (3,) float arrays (as the node passes them: their own fast checks)
    # friction too small to hold anything (the thin cones' divided rows would overflow)
    ({'mu': 1e-7}, r'`mu` / `safety_factor` must be at least 1e-06 .* got 1e-07'),
    ({'mu': 1e-5, 'safety_factor': 20.0}, r'`mu` / `safety_factor` must be at least 1e-06'),
    ({'mu': np.array([0.5, 1e-12, 0.5])}, r'`mu` / `safety_factor` .* got 1e-12'),
    ({'mu': [0.5, 0.5, 1e-300]}, r'`mu` / `safety_factor` .* got 1e-300'),
    # friction beyond any contact's (far out the solvers had lost the answer)
    ({'mu': 1e3 * (1 + 1e-12)}, r'`mu` / `safety_factor` must be at most 1000 .* got 1000.0'),
    ({'mu': 5e3, 'safety_factor': 2.0}, r'`mu` / `safety_factor` must be at most 1000'),
    ({'mu': np.array([0.5, 1e9, 0.5])}, r'must be at most 1000 .* got 1000000000\.0'),
    ({'mu': [0.5, 0.5, 1e55]}, r'`mu` / `safety_factor` must be at most .* got 1e\+55'),
    ({'mu': np.array([0.5, 0.5, 0.5]), 'safety_factor': 10 ** 400}, '`safety_factor`'),
    ({'mu': np.array([0.5, math.nan, 0.5])}, '`mu` must be finite and > 0, got nan'),
    ({'mu': np.array([0.5, 0.5, -0.1])}, '`mu` must be finite and > 0, got -0.1'),
    ({'min_force': np.array([0.0, -1.0, 0.0])}, '`min_force` must be finite and >= 0'),
    ({'max_force': np.array([5.0, 0.0, 5.0])}, '`max_force` must be > 0'),
    ({'min_force': np.array([0.0, 3.0, 0.0]), 'max_force': np.array([5.0, 2.0, 5.0])},
     r'`min_force` must not exceed `max_force`, got 3.0 > 2.0'),
    # one actuator: no common force within the limits (it had been 'optimal' above one)
    ({'min_force': np.array([0.0, 0.0, 2.7]), 'max_force': np.array([30.0, 1.7, 30.0]),
      'objective': 'equal'}, r"objective 'equal' needs one force .* got 2.7 > 1.7"),
    ({'min_force': [0.0, 0.0, 2.7], 'max_force': [30.0, 1.7, 30.0], 'objective': 'equal'},
     r"objective 'equal' needs one force"),
    ({'mu': np.array([0.5, 0.5, 0.5]), 'objective': 'least'}, '`objective`'),
    ({'mu': np.array([0.5, 0.5, 0.5]), 'safety_factor': 0.5}, '`safety_factor`'),
    ({'objective': 'least'}, '`objective`'),
    ({'objective': None}, '`objective`'),
    ({'warm_start': object()}, '`warm_start`'),
])
def test_bad_arguments(kwargs, match):
    args = {'mu': 0.5}
    args.update(kwargs)
    with pytest.raises(GraspError, match=match):
        min_normal_forces(cylinder(), WEIGHT, **args)


@pytest.mark.parametrize('batch', [False, True])
def test_no_finite_best_effort_has_no_margins(batch):
    """Forces NaN (the least-bad ratio only at an unbounded squeeze): margins NaN, not 1."""
    g = antipodal_plus_one()
    if batch:
        g = Grasp(g.points[None], g.normals[None])
    r = min_normal_forces(g, WEIGHT, 0.5, objective='equal')
    assert np.all(r.status == 'infeasible') and np.all(r.best_effort)
    assert np.isnan(r.normal_forces).all()
    assert np.isnan(r.friction_use).all() and np.isnan(r.slip_margin).all()


def test_equal_needs_a_common_force_within_the_limits():
    """A batch raises for such a member, as for ``min_force > max_force``; 'sum' solves it."""
    g = Grasp(np.stack([cylinder().points] * 2), np.stack([cylinder().normals] * 2))
    lo = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 8.0]])
    hi = np.array([[30.0, 30.0, 30.0], [30.0, 7.0, 30.0]])
    with pytest.raises(GraspError, match=r"objective 'equal' needs one force .* 8.0 > 7.0"):
        min_normal_forces(g, WEIGHT, 0.5, min_force=lo, max_force=hi, objective='equal')
    r = min_normal_forces(g, WEIGHT, 0.5, min_force=lo, max_force=hi)
    assert (r.status == 'optimal').all()
    assert (r.normal_forces >= lo - 1e-12).all() and (r.normal_forces <= hi + 1e-12).all()
    r1 = min_normal_forces(cylinder(), WEIGHT, 0.5, min_force=lo[1], max_force=hi[1])
    np.testing.assert_allclose(r.normal_forces[1], r1.normal_forces, rtol=1e-9)


@pytest.mark.parametrize('load', [[0, 0, -10], [0, 0, math.nan, 0, 0, 0], 'heavy'])
def test_bad_load(load):
    with pytest.raises(GraspError, match='`load`'):
        min_normal_forces(cylinder(), load, 0.5)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf, -1e200])
@pytest.mark.parametrize('c', range(6))
def test_a_bad_component_of_a_float_array_load(c, bad):
    # (a float64 array takes the one-grasp fast check: it had let a NaN through anywhere
    # but in the first component, and returned NaN forces)
    load = np.array(WEIGHT, dtype=float)
    load[c] = bad
    match = '`load` must be finite' if not math.isfinite(bad) else '`load` components'
    for g in (cylinder(), Grasp(cylinder().points[None], cylinder().normals[None])):
        with pytest.raises(GraspError, match=match):
            min_normal_forces(g, load, 0.5)


@pytest.mark.parametrize('batch', [False, True])
def test_load_beyond_the_range_is_an_error(batch):
    """A load of 1e200 N overflowed the solvers' squares (inf, NaN or ZeroDivisionError)."""
    g = cylinder()
    if batch:
        g = Grasp(g.points[None], g.normals[None])
    load = np.array([0.0, 0.0, -1e200, 0.0, 0.0, 0.0])
    for hi in (math.inf, 5.0):
        with pytest.raises(GraspError, match=r'`load` components must be at most 1e\+100'):
            min_normal_forces(g, load, 0.9, max_force=hi)
    r = min_normal_forces(g, load * 1e-103, 0.9)      # 1e97 N: still solved, homogeneous
    np.testing.assert_allclose(np.ravel(r.normal_forces), 1e97 / 3 / 0.9, rtol=1e-12)


def test_grasp_method_delegates():
    g = cylinder()
    a = g.min_normal_forces(WEIGHT, 0.5, objective='max')
    b = min_normal_forces(g, WEIGHT, 0.5, objective='max')
    np.testing.assert_array_equal(a.normal_forces, b.normal_forces)
    with pytest.raises(GraspError, match='`mu`'):
        g.min_normal_forces(WEIGHT, -1.0)


def test_fast_result_matches_the_dataclass():
    """The single-grasp path builds results field by field: the names must be the fields."""
    import dataclasses
    from grasp_friction_node import grip
    res = min_normal_forces(cylinder(), WEIGHT, 0.5)
    assert list(vars(res)) == [f.name for f in dataclasses.fields(grip.GripResult)]
    # the arrays are views of one buffer: each its own shape, contiguous, no overlap
    shapes = {'normal_forces': (3,), 'friction_wrenches': (3, 6), 'slip_margin': (3,),
              'friction_use': (3,)}
    for name, shape in shapes.items():
        a = getattr(res, name)
        assert a.shape == shape and a.flags.c_contiguous and a.dtype == float
    arrays = [getattr(res, n) for n in shapes]
    for i, a in enumerate(arrays):
        assert not any(np.shares_memory(a, b) for b in arrays[i + 1:])
    np.testing.assert_allclose(res.slip_margin, 1.0 - res.friction_use, rtol=0, atol=0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.status = 'x'
    assert res == dataclasses.replace(res)
    assert 'normal_forces=' in repr(res)


@pytest.mark.parametrize('kind', ['generic', 'parallel', 'infinity'])
def test_walk_agrees_with_the_interior_point(kind, monkeypatch):
    """
    The active-set walk and the interior point are two routes to one optimum.

    Cold ``'sum'`` with the walk on (it settles most of these) and off (interior point plus
    polish): same status, forces to 1e-9 of their scale; then a warm chain on a drifting load
    (the unrolled vertex and edge Newton) against cold solves of the same loads.
    """
    from grasp_friction_node import _socp, _walk
    rng = np.random.default_rng({'generic': 11, 'parallel': 12, 'infinity': 13}[kind])
    settled = 0
    for _ in range(40):
        P, n, load = random_case(rng, kind)
        g = Grasp(P, n)
        mu = rng.uniform(0.6, 1.5)
        monkeypatch.setattr(_socp, 'WALK', True)
        walk_calls = []
        real = _walk.cold_sum
        monkeypatch.setattr(_walk, 'cold_sum',
                            lambda *a: walk_calls.append(real(*a)) or walk_calls[-1])
        r1 = min_normal_forces(g, load, mu)
        settled += bool(walk_calls and walk_calls[0] is not None)
        monkeypatch.setattr(_walk, 'cold_sum', real)
        monkeypatch.setattr(_socp, 'WALK', False)
        r2 = min_normal_forces(g, load, mu)
        assert r1.status == r2.status
        if r1.status == 'optimal':
            scale = np.abs(r2.normal_forces).max()
            np.testing.assert_allclose(r1.normal_forces, r2.normal_forces, atol=1e-9 * scale)
            monkeypatch.setattr(_socp, 'WALK', True)
            prev = r1.warm_start
            for step in range(1, 6):
                ld = load * (1.0 + 0.01 * step) + 0.02 * step * np.r_[1.0, 0, 0, 0, 0, 0]
                rw = min_normal_forces(g, ld, mu, warm_start=prev)
                rc = min_normal_forces(g, ld, mu)
                prev = rw.warm_start
                assert rw.status == rc.status, (rw.status, rc.status)
                if rw.status != 'optimal':
                    continue
                # the total to 1e-9; the forces to 1e-4 of their scale: where no active set
                # certifies (a flat optimum) the interior point's forces are that loose
                assert rw.normal_forces.sum() == pytest.approx(rc.normal_forces.sum(),
                                                               rel=1e-9)
                scale = max(1.0, np.abs(rc.normal_forces).max())
                np.testing.assert_allclose(rw.normal_forces, rc.normal_forces,
                                           atol=1e-4 * scale)
    assert settled >= 10        # the walk did take part


def infeasible_cases(rng, count):
    """Random single grasps whose load exceeds finite limits: finite best efforts."""
    kinds = ('generic', 'parallel', 'infinity')
    out = []
    while len(out) < count:
        kind = kinds[len(out) % 3]
        P, n = random_grasp(rng, kind, scale=0.1)
        g = Grasp(P, n)
        load = -(rng.uniform(0.5, 2.0, size=3) @ g.nu) + rng.normal(size=6) * np.r_[
            3, 3, 3, 0.3, 0.3, 0.3]
        mu = rng.uniform(0.3, 1.2) if rng.uniform() < 0.5 else rng.uniform(0.3, 1.2, 3)
        hi = float(rng.uniform(2.0, 20.0))
        r = min_normal_forces(g, load, mu, max_force=hi)
        if r.status == 'infeasible' and np.isfinite(r.normal_forces).all():
            out.append((g, load, mu, hi))
    return out


@pytest.mark.parametrize('objective', ['sum', 'max'])
def test_unique_best_effort_is_the_least_total(objective, monkeypatch):
    """
    A best effort certified as a strict minimum is also the least-total stage's answer.

    The solver skips the least-total stage where Newton's method on the ratio problem's
    KKT system ends at a strict minimum (positive multipliers, positive definite reduced
    Hessian: the least-bad forces are unique). Forcing the stage must give the same
    forces, up to the square root of its ``BEST_EFFORT_SLACK`` (it widens the cones).
    """
    from grasp_friction_node import _socp, grip
    from grasp_friction_node.grip import BEST_EFFORT_SLACK
    real = _socp.strict_minimum
    real_lt = grip._least_total
    seen = []

    def spy(*args, **kwargs):
        seen.append(real(*args, **kwargs))
        return seen[-1]
    strict = 0
    for g, load, mu, hi in infeasible_cases(np.random.default_rng(7), 40):
        seen.clear()
        monkeypatch.setattr(_socp, 'strict_minimum', spy)
        r1 = min_normal_forces(g, load, mu, max_force=hi, objective=objective)
        if not any(seen):
            continue
        strict += 1
        # the least-total stage by the walk / interior point, without the ratio's pattern
        monkeypatch.setattr(grip, '_least_total',
                            lambda c, w, rho, N, pattern=None: real_lt(c, w, rho, N))
        r2 = min_normal_forces(g, load, mu, max_force=hi, objective=objective)
        monkeypatch.setattr(grip, '_least_total', real_lt)
        assert r1.status == r2.status == 'infeasible' and r1.best_effort
        scale = np.abs(r2.normal_forces).max()
        np.testing.assert_allclose(r1.normal_forces, r2.normal_forces,
                                   atol=30 * math.sqrt(BEST_EFFORT_SLACK) * scale)
        # the skipped stage can only trade worst ratio for total, by its slack
        assert r1.friction_use.max() <= r2.friction_use.max() * (1 + 1e-12)
        assert r1.normal_forces.sum() >= r2.normal_forces.sum() * (1 - 1e-9)
    assert strict >= 20


def test_two_fingers_pinned_best_effort_is_certified():
    """
    Certify a best effort with two fingers at the worst ratio and no limit active.

    A KKT point with two rows in four unknowns (Newton's method on the full KKT system).
    The demo's tilted, shaken grasp at 0.55 s asks for more friction than ``mu = 0.5``
    gives. Its best effort has fingers 1 and 2 at the same worst ratio and finger 3
    below it; no other forces within 1e-4 relative of it do better on the worst ratio.
    """
    from grasp_friction_node.scenario import generate
    sc = generate(duration=8.0, rate=100.0, contacts_rate=25.0, tilt_deg=50.0,
                  shake_accel=8.0)
    from grasp_friction_node import _socp
    g = Grasp(sc.points, sc.normals)
    real = _socp.min_max_ratio
    out = []
    try:
        _socp.min_max_ratio = lambda *a, **k: out.append(real(*a, **k)) or out[-1]
        r = g.min_normal_forces(sc.wrenches[563], 0.5, max_force=100.0)
    finally:
        _socp.min_max_ratio = real
    # certified on two surfaces (two rows for the four unknowns N, rho), a strict minimum
    assert out and out[-1][3] == ((_socp.SURFACE, 0), (_socp.SURFACE, 1))
    assert r.status == 'infeasible' and r.best_effort
    use = r.friction_use
    assert use[0] == pytest.approx(use[1], rel=1e-9) and use[2] < 0.9 * use[0]
    assert (r.normal_forces < 99.0).all() and (r.normal_forces > 0.1).all()
    assert r.required_mu == pytest.approx(0.5 * use.max(), rel=1e-9)
    rng = np.random.default_rng(3)
    g_, G = g.friction_affine(sc.wrenches[563])
    for _ in range(2000):
        N = r.normal_forces * (1 + 1e-4 * rng.normal(size=3))
        f = g_ + G @ N
        worst = (np.linalg.norm(f, axis=1) / (0.5 * N)).max()
        assert worst >= use.max() * (1 - 1e-12)


def test_feasible_far_out_along_the_squeeze():
    """
    A load held only by forces ~20x its friction scale, one finger near its apex.

    Both one-grasp interior points stopped there (a dual cone's determinant cancelled to
    zero as the duals grew), and the min-max ratio's infimum, 0.974, lies at an unbounded
    squeeze: the load was reported infeasible with NaN forces (an audit's case,
    2026-12-15). Below one, the ratio proves it holdable; the batch's interior point,
    run on it as a batch of one, solves it, as a batch does (Clarabel: 3 105.397 N).
    """
    P = np.array([[0.010218705096784981, 0.010900771883264684, -0.012434659026995861],
                  [-0.014342039670019537, -0.004003111503776342, 0.00337997874635224],
                  [-0.04588098722976241, -0.0059965862983627815, 0.018020144659175993]])
    n = np.array([[-2.519624599085843, -0.6517339140195506, 0.6509137641094558],
                  [0.8567259891693544, 0.22160340169967968, -0.22132453327489604],
                  [0.5888594308645331, 0.5246400380333027, 0.9374320427900211]])
    load = np.array([8.410381918711218, -3.683701749272769, 0.17472569639966679,
                     0.011983302430997692, -0.008615608750814215, 0.3468474793868668])
    mu, s = 0.5605872536958152, 1.390357882554965
    r = min_normal_forces(Grasp(P, n), load, mu, safety_factor=s)
    rb = min_normal_forces(Grasp(P[None], n[None]), load[None], mu, safety_factor=s)
    assert r.status == rb.status[0] == 'optimal'
    np.testing.assert_allclose(r.normal_forces, rb.normal_forces[0], rtol=1e-9)
    assert r.normal_forces.sum() == pytest.approx(3105.397, rel=1e-6)
    check_solution(Grasp(P, n), load, r, mu, s, 0.0, math.inf, tol=1e-9)


def test_batch_member_solved_without_a_certificate_is_exact():
    """
    A batch member the interior point solves but no active set certifies goes one by one.

    Member 1 (finger 1 near its apex) was accepted from the batched interior point because
    its cones held to the tolerance: 2.9e-9 N slack, 3.5e-8 relative off the forces that
    one grasp finds (an audit's case, 2026-12-15; it needed member 0 beside it).
    """
    P = np.array([[[0.02581433790249512, -0.006879452898214264, -0.2750994132698304],
                   [0.04703191605270906, -0.23175982391109154, 0.09917941306326863],
                   [0.07819563223299338, 0.10711302310915581, 0.10680870030935104]],
                  [[-0.14078280232708937, -0.12315711840918059, 0.05244232740056879],
                   [0.05000414965101511, 0.11309841929852474, 0.04633544189650073],
                   [-0.03756191213623012, 0.2770919605375862, 0.24351430340188818]]])
    n = np.array([[[0.6624026057298917, -0.264854130224801, 0.7007674918438452],
                   [-0.6003957648039482, 0.5764023847605179, -0.5543331276839497],
                   [-0.25374172539386824, -0.6693814448791173, -0.6982432370210885]],
                  [[0.2044971285702918, 0.9369601461106409, 0.28334891742661034],
                   [-0.2044971285702918, -0.9369601461106409, -0.28334891742661034],
                   [-0.04129252677305452, -0.9974284073842317, -0.058579001149317]]])
    load = np.array([[-0.3770927135023928, 0.9486652125899944, 0.10299299470999831,
                      0.09745719582832708, 0.3212747365727429, 0.1057836374015812],
                     [0.2791396227508819, 2.4635705146598297, 0.21009165523272227,
                      -0.19033183649474955, 0.03263873869483473, 0.020917481234832662]])
    mu = np.array([[1.558125155687813] * 3, [7.1528680289301025] * 3])
    lo = np.array([[0.6265772660988833] * 3, [0.0] * 3])
    hi = np.array([[19.845571353159766, 33.78660933352264, 29.919141885760993],
                   [math.inf] * 3])
    s = 2.1320651324407063
    rb = min_normal_forces(Grasp(P, n), load, mu, safety_factor=s, min_force=lo,
                           max_force=hi)
    for j in range(2):
        r1 = min_normal_forces(Grasp(P[j], n[j]), load[j], mu[j], safety_factor=s,
                               min_force=lo[j], max_force=hi[j])
        assert rb.status[j] == r1.status == 'optimal'
        np.testing.assert_allclose(rb.normal_forces[j], r1.normal_forces, rtol=1e-12,
                                   atol=1e-12 * r1.normal_forces.max())
        check_solution(Grasp(P[j], n[j]), load[j], rb, mu[j], s, lo[j], hi[j], tol=1e-12,
                       member=j)


def test_max_second_stage_converges_to_rounding():
    """
    A ``'max'`` whose least-total stage is nearly one point: certified only once converged.

    The second stage (``sum`` with ``N <= t``) has almost no interior here; warm-started
    from the first stage, Newton had not converged after its 8 steps (1e-5 from the
    optimum) but passed the certificate, whose 1e-9 is relative to ``max(1, |N|)`` in the
    scaled problem, where these forces are below 0.2: the cones of fingers 1 and 3 came
    out 5.6e-9 and 7.2e-9 N off (a review's case, 2026-12-15). Converged, they hold to
    rounding.
    """
    P = np.array([[-0.40868146365607494, 0.008660287534471905, 0.3416037537337866],
                  [-0.18358337266017763, 0.880613682937888, -0.563877072825353],
                  [-0.3574818178483227, 0.004846588138758703, 0.0937026068968824]])
    n = np.array([[-0.7928820321817918, -0.47781750194615175, 0.3781911129008869],
                  [0.5190786239328131, 0.596617255805833, -0.6120500243041694],
                  [0.5371820375659107, -0.437392466805749, 0.7211957352190307]])
    load = np.array([-0.4594556726904811, -0.5954954228975083, 0.2638785565383306,
                     -0.04229923397535552, 0.47721958283095867, 0.37196990099829835])
    r = min_normal_forces(Grasp(P, n), load, 0.5, objective='max')
    assert r.status == 'optimal'
    N = r.normal_forces
    slack = 0.5 * N - np.linalg.norm(r.friction_wrenches[:, :3], axis=1)
    assert slack.min() >= -1e-13 * N.max()
    # the least largest force is finger 2's, and the least total below it agrees with
    # the first stage's point (the set is that point: the first stage's strict minimum).
    # The set is thin: relaxing the limit by 1e-12 lowers its least total by 3e-8 relative
    # (about 0.03 sqrt(relaxation)), so rounding in the limit and the cones moves the
    # 'sum' solve's total by ~1e-9
    assert N.argmax() == 1
    first = min_normal_forces(Grasp(P, n), load, 0.5, objective='sum', max_force=N.max())
    assert first.normal_forces.sum() == pytest.approx(N.sum(), rel=1e-8)


def test_face_of_least_bad_forces_least_total():
    """
    On a face of least-bad forces, the least total is found on the ratio's active set.

    The demo's antipodal pair (fingers 1 and 3) squeezes finger 2's friction along one
    direction only, so with finger 2 at its force limit its worst ratio is the same along
    a line of forces (a face of minimisers). The answer is that face's least-total point:
    the worst ratio exactly the least, and the same forces as the least-total stage by
    the walk / interior point with its cones widened by ``BEST_EFFORT_SLACK`` (which
    trades about the square root of the slack in total for it). (Until session 9 Newton
    on the face's 'sum' pattern certified a point here after its 8 steps, 3e-6 from where
    it converges, which does not pass; the widened problem, which has the last word,
    gives the same forces to the last bit either way.)
    """
    from grasp_friction_node import grip
    from grasp_friction_node.scenario import generate
    sc = generate(duration=1.5, rate=1000.0, contacts_rate=100.0, tilt_deg=50.0,
                  shake_accel=8.0)
    g = Grasp(sc.points, sc.normals)
    load = sc.wrenches[686]
    r = g.min_normal_forces(load, 0.5, max_force=100.0)
    assert r.status == 'infeasible'
    assert r.normal_forces[1] == pytest.approx(100.0, rel=1e-12)
    real = grip._least_total
    try:
        again = g.min_normal_forces(load, 0.5, max_force=100.0)
        np.testing.assert_array_equal(again.normal_forces, r.normal_forces)
        grip._least_total = lambda c, w, rho, N, pattern=None: real(c, w, rho, N)
        ref = g.min_normal_forces(load, 0.5, max_force=100.0)
    finally:
        grip._least_total = real
    rho = ref.friction_use.max()
    assert r.friction_use.max() <= rho * (1 + 1e-12)
    np.testing.assert_allclose(r.normal_forces, ref.normal_forces, rtol=1e-5)
    assert r.normal_forces.sum() == pytest.approx(ref.normal_forces.sum(), rel=1e-6)
    assert r.required_mu == pytest.approx(0.5 * r.friction_use.max(), rel=1e-9)


def test_batched_ratio_tail_one_by_one(monkeypatch):
    """
    Solve a batch's last few ratio problems one by one, with the batched answers.

    The least-bad ratio and ``required_mu`` are those of every member iterating batched
    to the end.
    """
    from grasp_friction_node import _socp
    cases = infeasible_cases(np.random.default_rng(13), 12)
    P = np.stack([c[0].points for c in cases])
    n = np.stack([c[0].normals for c in cases])
    load = np.stack([c[1] for c in cases])
    hi = np.stack([[c[3]] * 3 for c in cases])
    out = {}
    for tail in (0, _socp.SCALAR_TAIL):
        assert tail == 0 or tail >= len(cases)       # the default: all of them one by one
        monkeypatch.setattr(_socp, 'SCALAR_TAIL', tail)
        r = min_normal_forces(Grasp(P, n), load, 0.5, max_force=hi)
        out[tail] = (r.status, r.friction_use.max(axis=-1), np.asarray(r.required_mu))
    (s0, u0, q0), (s1, u1, q1) = out.values()
    assert (s0 == 'infeasible').all() and (s1 == s0).all()
    np.testing.assert_allclose(u1, u0, rtol=1e-8)
    np.testing.assert_allclose(q1, q0, rtol=1e-8)


#: A grasp whose friction coefficient is 2e-7 below its ``required_mu`` (a review's case): the
#: batch's second interior-point run had certified a vertex 4.6e-7 outside a cone there.
_NEAR_BOUNDARY = {
    'P': [[-0.2595228327209974, -0.1491436348643283, 0.07297586729824466],
          [-0.04465694063385672, 0.16693483374945656, 0.04776837423544533],
          [-0.2064421735610604, -0.08493482405775422, -0.32942984741681874]],
    'n': [[0.37460995639621814, -0.8943119074497147, -0.244690810539498],
          [-0.8879424040601651, 0.42286716908897726, 0.18094652353258697],
          [0.3730239488408411, 0.910231991258392, 0.17980782986557706]],
    'load': [0.19665833207599842, -0.5419074326749904, 0.013758520797408635,
             -0.474107596914242, 0.18617400643015888, -0.32521541914668634],
    'mu': 0.057509747204540024}


def test_batch_near_the_boundary_holds_every_cone():
    """
    Near ``mu = required_mu`` a batch's optimal forces hold every cone to 1e-9 of the squeeze.

    The fast path's certificate has residuals relative to ``max(1, |N|)``; near the
    feasibility boundary the scaled forces are far below one, so it also asks each cone to
    hold to 1e-9 of its own ``mu_i N_i``. The review's member, batched, is as infeasible as
    for one grasp. On 90 members with ``mu`` near their ``required_mu``: those more than
    ``FEASIBILITY_TOLERANCE`` below it are infeasible; the optimal ones use at most
    ``1 + FEASIBILITY_TOLERANCE`` of their friction (on the boundary the least-bad point is
    the answer), at most ``1 + 1e-9`` where ``mu`` is above ``required_mu``, and their
    forces are one grasp's where ``mu`` is 1e-6 above it (nearer, batch and one grasp can
    fall on either side of the tolerance and keep the least-bad point or the least total).
    """
    from grasp_friction_node.grip import FEASIBILITY_TOLERANCE
    c = _NEAR_BOUNDARY
    P, n, load = np.array(c['P']), np.array(c['n']), np.array(c['load'])
    r1 = min_normal_forces(Grasp(P, n), load, c['mu'])
    rb = min_normal_forces(Grasp(P[None], n[None]), load[None], c['mu'])
    assert r1.status == rb.status[0] == 'infeasible'
    rng = np.random.default_rng(41)
    cases = [random_case(rng, kind) for kind in ('generic', 'parallel', 'infinity') * 30]
    P = np.stack([c[0] for c in cases])
    n = np.stack([c[1] for c in cases])
    load = np.stack([c[2] for c in cases])
    req = np.asarray(min_normal_forces(Grasp(P, n), load, 1.0).required_mu)
    eps = rng.choice([-1e-6, -3e-7, -1e-8, 1e-9, 1e-8, 1e-7, 1e-6], size=len(cases))
    mu = req * (1.0 + eps)
    rb = min_normal_forces(Grasp(P, n), load, mu[:, None])
    opt = rb.status == 'optimal'
    assert opt.sum() >= 30 and not opt[eps < -2 * FEASIBILITY_TOLERANCE].any()
    use = rb.friction_use.max(axis=-1)
    assert (use[opt] <= 1.0 + FEASIBILITY_TOLERANCE).all(), use[opt].max()
    assert (use[opt & (eps > 0)] <= 1.0 + 1e-9).all(), use[opt & (eps > 0)].max()
    inside = np.flatnonzero(opt & (eps >= 1e-6))
    assert inside.size >= 5
    for b in inside:
        r1 = min_normal_forces(Grasp(P[b], n[b]), load[b], mu[b])
        assert r1.status == 'optimal'
        np.testing.assert_allclose(rb.normal_forces[b], r1.normal_forces, rtol=1e-6)


def _no_fast_path(cones):
    """Stand-in for ``_socp._fast_batch`` that certifies nothing (every member deferred)."""
    B = np.shape(cones.w[0] + 0.0 * cones.g[0][0])[0]
    nan = np.full(B, np.nan)
    return [nan, nan, nan], np.zeros(B, bool), np.full(B, -1), np.zeros(B, int)


@pytest.mark.parametrize('tail', [0, 20, 100])
def test_deferred_members_equal_the_batch_without_deferral(tail, monkeypatch):
    """
    Members that the fast path leaves are solved after the ratio problem, with one answer.

    Without force limits such a member skips the general interior point until the ratio
    problem has found it feasible; then the interior point (batched: ``tail`` 0) or one
    grasp's path (one by one: ``tail`` 20, more than the feasible members, fewer than all)
    solves it; where no more than ``tail`` members are left at all (100), they go one by
    one at once. With the fast path certifying nothing, every member takes one of those
    ways: the statuses are the same as the batch's own, the least forces equal to 1e-9 of
    their scale, the best efforts as bad.
    """
    from grasp_friction_node import _socp, grip
    rng = np.random.default_rng(31)
    cases = [random_case(rng, kind) for kind in ('generic', 'parallel', 'infinity') * 10]
    P = np.stack([c[0] for c in cases])
    n = np.stack([c[1] for c in cases])
    load = np.stack([c[2] for c in cases]) * rng.uniform(0.5, 3.0, size=(len(cases), 1))
    mu = rng.uniform(0.2, 1.0, size=(len(cases), 1))
    r0 = min_normal_forces(Grasp(P, n), load, mu)
    feasible = r0.status == 'optimal'
    assert 10 <= feasible.sum() <= 20 < len(cases)
    calls = {'one': 0, 'main': 0}
    real_one, real_main = grip._one, grip._batch_main

    def one(*args):
        calls['one'] += 1
        return real_one(*args)

    def main(*args, **kwargs):
        calls['main'] += kwargs.get('defer') is None
        return real_main(*args, **kwargs)
    monkeypatch.setattr(_socp, '_fast_batch', _no_fast_path)
    monkeypatch.setattr(grip, 'ONE_BY_ONE_TAIL', tail)
    monkeypatch.setattr(grip, '_one', one)
    monkeypatch.setattr(grip, '_batch_main', main)
    r1 = min_normal_forces(Grasp(P, n), load, mu)
    # the deferred feasible members went the way that ``tail`` sets
    assert calls['one'] >= {0: 0, 20: feasible.sum(), 100: len(cases)}[tail]
    assert calls['main'] >= (tail == 0)
    assert (r1.status == r0.status).all()
    scale = np.abs(r0.normal_forces[feasible]).max(axis=-1, keepdims=True)
    diff = np.abs(r1.normal_forces[feasible] - r0.normal_forces[feasible])
    assert (diff <= 1e-9 * scale).all(), diff.max(axis=-1) / scale[:, 0]
    np.testing.assert_allclose(r1.normal_forces.sum(axis=-1)[feasible],
                               r0.normal_forces.sum(axis=-1)[feasible], rtol=1e-10)
    np.testing.assert_allclose(r1.friction_use.max(axis=-1)[~feasible],
                               r0.friction_use.max(axis=-1)[~feasible], rtol=1e-8)


@pytest.mark.parametrize('tail', [0, 100])
def test_batch_least_total_one_by_one_or_batched(tail, monkeypatch):
    """
    A batch's least-total stage of best efforts, one by one or batched, equals one grasp's.

    Below ``ONE_BY_ONE_TAIL`` members it goes one by one (``tail`` 100 here); above, by a
    batched solve on cones widened by ``BEST_EFFORT_SLACK`` (``tail`` 0): the forces are
    within the slack's square root of one grasp's, and no worse than its worst ratio.
    """
    from grasp_friction_node import grip
    from grasp_friction_node.grip import BEST_EFFORT_SLACK
    cases = infeasible_cases(np.random.default_rng(17), 12)
    P = np.stack([c[0].points for c in cases])
    n = np.stack([c[0].normals for c in cases])
    load = np.stack([c[1] for c in cases])
    hi = np.stack([[c[3]] * 3 for c in cases])
    mu = np.stack([np.broadcast_to(c[2], 3) for c in cases])
    monkeypatch.setattr(grip, 'ONE_BY_ONE_TAIL', tail)
    rb = min_normal_forces(Grasp(P, n), load, mu, max_force=hi)
    assert rb.best_effort.all()
    for b, (g, ld, m, h) in enumerate(cases):
        r1 = min_normal_forces(g, ld, m, max_force=h)
        scale = np.abs(r1.normal_forces).max()
        np.testing.assert_allclose(rb.normal_forces[b], r1.normal_forces,
                                   atol=30 * math.sqrt(BEST_EFFORT_SLACK) * scale)
        assert rb.friction_use[b].max() <= r1.friction_use.max() * (1 + 1e-8)


def _ratio_cones(hi, rng=None):
    """Cones of the min-max ratio problem (scaled units) with the upper limits ``hi``."""
    from grasp_friction_node import _socp
    if rng is None:             # no interaction: each ratio |g_i| / N_i falls with N_i
        g = [[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]]
        G = [[[0.0] * 3, [0.0] * 3] for _ in range(3)]
    else:
        g = [rng.normal(size=2).tolist() for _ in range(3)]
        G = [(0.4 * rng.normal(size=(2, 3))).tolist() for _ in range(3)]
    return _socp.Cones(g, G, [1.0] * 3, [0.0] * 3, list(hi))


@pytest.mark.parametrize('hi', [2e5, 5e5, 2e6])
def test_best_effort_at_large_finite_limits_is_finite(hi):
    """Forces at a finite limit far above the load's scale are no unbounded squeeze."""
    from grasp_friction_node import _socp
    r = _socp.min_max_ratio(_ratio_cones([hi] * 3), _socp.SCALAR)
    assert r[2] and max(r[1]) == pytest.approx(hi, rel=1e-9)
    assert r[0] == pytest.approx(math.sqrt(2.0) / hi, rel=1e-9)   # finger 3 at its limit
    c = _ratio_cones([hi] * 3)
    arr = lambda v: np.full(40, v)      # noqa: E731
    cb = _socp.Cones([[arr(a) for a in gi] for gi in c.g],
                     [[[arr(a) for a in r] for r in Gi] for Gi in c.G],
                     [arr(v) for v in c.w], [arr(v) for v in c.lo], [arr(v) for v in c.hi])
    rb = _socp.min_max_ratio(cb, _socp.BATCH)
    assert rb[2].all() and np.allclose(rb[0], math.sqrt(2.0) / hi, rtol=1e-9)


def test_best_effort_with_a_limit_below_the_start():
    """
    Check a finger limited below the iteration's start (1e-3 scaled): the start is clipped.

    The start used to stay outside the box, where no step could improve on it: the ratio
    came out up to 3.6 times too large. Limits this far below the load's scale leave the
    answer uncertified, good to ~1e-5 relative (docs/grip.md).
    """
    from grasp_friction_node import _socp
    rng = np.random.default_rng(8)
    for _ in range(20):
        c = _ratio_cones([2e-4, 5e-4, math.inf], rng)
        rho, N, finite = _socp.min_max_ratio(c, _socp.SCALAR)[:3]
        assert finite and all(lo <= n <= h for n, lo, h in zip(N, c.lo, c.hi))
        # no point of a grid over the box is better
        best = math.inf
        for a in np.linspace(0, 1, 9)[1:]:
            for b in np.linspace(0, 1, 9)[1:]:
                for t in np.geomspace(1e-3, 1e3, 13):
                    q = _socp.ratios(c, [a * c.hi[0], b * c.hi[1], t], _socp.SCALAR)
                    best = min(best, max(q))
        assert rho <= best * (1 + 1e-5)


@pytest.mark.parametrize('max_force', [math.inf, 3e6, 3e7, 1e9])
def test_batch_equals_single_on_the_pinch_at_any_limit(max_force):
    """
    Check the antipodal-plus-one grasp in a batch and alone, with limits up to 1e8 x the load.

    Its third finger idles at its apex, which the batch's solvers do not settle; the batch
    used to report it infeasible (no limit), return a feasible but not least command at
    the limit (3e6 N), and a limit beyond 1e6 times the load's scale made the single grasp
    infeasible too. Now such members go one by one, and such a limit counts as none for
    the solvers (the answer is checked against it).
    """
    g = antipodal_plus_one()
    k = 0.2
    one = min_normal_forces(g, WEIGHT, k, max_force=max_force)
    assert one.status == 'optimal'
    np.testing.assert_allclose(one.normal_forces, [5 / k, 5 / k, 0.0], atol=1e-8)
    gb = Grasp(np.stack([g.points] * 3), np.stack([g.normals] * 3))
    many = min_normal_forces(gb, WEIGHT, k, max_force=max_force)
    assert list(many.status) == ['optimal'] * 3
    np.testing.assert_allclose(many.normal_forces, [[5 / k, 5 / k, 0.0]] * 3, atol=1e-8)
    np.testing.assert_allclose(many.required_mu, one.required_mu, atol=1e-9)


def _infeasible_batch(rng, count, hi=math.inf):
    """Draw a batch of grasps and loads that ``mu = 0.5`` cannot hold (no or finite limits)."""
    P, n, L = [], [], []
    kinds = ('generic', 'parallel', 'infinity')
    while len(P) < count:
        p, nn = random_grasp(rng, kinds[len(P) % 3], scale=0.1)
        g = Grasp(p, nn)
        load = -(rng.uniform(0.5, 2.0, size=3) @ g.nu) + rng.normal(size=6) * np.r_[
            1, 1, 1, 0.05, 0.05, 0.05]
        if min_normal_forces(g, load, 0.5, max_force=hi).status == 'infeasible':
            P.append(p)
            n.append(nn)
            L.append(load)
    return np.stack(P), np.stack(n), np.stack(L)


@pytest.mark.parametrize('hi', [math.inf, 15.0])
def test_batched_ratio_polish_equals_one_grasp(hi):
    """
    Best efforts of a batch equal those of one grasp (the batched ratio polish).

    Batch members whose ratio iteration nears its end are polished by Newton's method on
    all their candidate active sets at once (``_ratio_newton``), at a finite point or at an
    unbounded squeeze (``s = 0``); certified members stop, and a certified strict minimum
    skips the least-total stage. Before, the batch iterated every member to convergence
    and ran the least-total stage with widened cones: totals up to 1.8 % apart from one
    grasp's. Now the worst ratios agree to 1e-11 and the forces to 1e-8, and the polish
    settles most members.
    """
    from grasp_friction_node import _socp
    P, n, L = _infeasible_batch(np.random.default_rng(11), 60, hi)
    real = _socp.min_max_ratio
    seen = []

    def spy(cones, ops, **kw):
        out = real(cones, ops, **kw)
        if ops is _socp.BATCH:
            seen.append(out)
        return out
    _socp.min_max_ratio = spy
    try:
        rb = min_normal_forces(Grasp(P, n), L, 0.5, max_force=hi)
    finally:
        _socp.min_max_ratio = real
    codes, finite = seen[0][3], seen[0][2]
    assert (codes >= 0).sum() >= 0.4 * finite.sum()
    unbounded = 0
    for j in range(len(P)):
        r1 = min_normal_forces(Grasp(P[j], n[j]), L[j], 0.5, max_force=hi)
        assert r1.status == rb.status[j] == 'infeasible' and rb.best_effort[j]
        if not np.isfinite(r1.normal_forces).all():
            unbounded += 1
            assert np.isnan(rb.normal_forces[j]).all()
            continue
        # a certified member agrees to rounding; the others to the iteration's stop (a
        # gain of 1e-9 in the ratio, which moves a degenerate minimiser by its root)
        tight = codes[j] >= 0
        np.testing.assert_allclose(rb.friction_use[j].max(), r1.friction_use.max(),
                                   rtol=1e-11 if tight else 1e-8)
        np.testing.assert_allclose(rb.normal_forces[j], r1.normal_forces,
                                   rtol=1e-8 if tight else 1e-4,
                                   atol=(1e-8 if tight else 1e-4) * r1.normal_forces.max())
    assert hi < math.inf or unbounded >= 5


def test_batched_ratio_at_an_unbounded_squeeze():
    """
    The batch's least worst ratio where it is approached as the squeeze grows (s = 0).

    Members are settled there by the closed form (:mod:`._plane`, before any iteration)
    or by the polish's ``s = 0`` certificate (``_settle``); both are checked against one
    grasp, whose iteration stops at a gain of 1e-9.
    """
    from grasp_friction_node import _plane, _socp
    P, n, L = _infeasible_batch(np.random.default_rng(12), 60)
    g = Grasp(P, n)
    r = min_normal_forces(g, L, 0.5)
    cones = _socp.cones_subset(_batch_cones(g, L, 0.5), np.arange(len(P)))
    settled, closed = [], []
    real, real_closed = _socp._settle, _plane.unbounded_infimum

    def spy(first, kinds, owner, xt, St, Lt, idx, *args):
        settled.extend(idx[owner[first[kinds[first] == 1]]].tolist())
        return real(first, kinds, owner, xt, St, Lt, idx, *args)

    def spy_closed(c, ops):
        out = real_closed(c, ops)
        if ops is _socp.BATCH and not closed:
            closed.extend(np.flatnonzero(out[0]).tolist())
        return out
    _socp._settle, _plane.unbounded_infimum = spy, spy_closed
    try:
        rho, N, fin, codes, _ = _socp.min_max_ratio(cones, _socp.BATCH)
    finally:
        _socp._settle, _plane.unbounded_infimum = real, real_closed
    assert (~fin).sum() >= 5 and (np.isnan(r.normal_forces).all(axis=1) == ~fin).all()
    assert len(closed) >= 5 and not fin[closed].any()
    settled += closed
    assert not fin[settled].any()
    # one grasp's iteration stops at a gain of 1e-9 (its infimum at s = 0 is not
    # certified): they agree to that, and the certified batch members are as low (to the
    # certificate's 1e-9 tolerance, in practice 1e-11)
    for j in np.flatnonzero(~fin):
        one = _socp.min_max_ratio(_socp.cones_member(cones, j), _socp.SCALAR)
        assert not one[2] and one[0] == pytest.approx(rho[j], rel=1e-8)
        if j in settled:
            assert rho[j] <= one[0] * (1 + 1e-10)
    # and with the polish off, the plain iteration agrees
    rho0, _, fin0 = _socp.min_max_ratio(cones, _socp.BATCH, polish=False)[:3]
    assert (fin0 == fin).all()
    np.testing.assert_allclose(rho, rho0, rtol=1e-8)
    assert (rho[settled] <= rho0[settled] * (1 + 1e-10)).all()


def _batch_cones(g, L, mu):
    """Build the scaled :class:`_socp.Cones` of a batch, as ``grip._batch`` does."""
    from grasp_friction_node import _socp
    gg, GG = g.friction_affine(L)
    F0 = np.linalg.norm(gg, axis=-1).max(axis=-1)
    gs = gg / F0[:, None, None]
    B = len(L)
    return _socp.Cones([[gs[:, i, a] for a in range(2)] for i in range(3)],
                       [[[GG[:, i, a, j] for j in range(3)] for a in range(2)]
                        for i in range(3)],
                       [np.full(B, mu)] * 3, [np.zeros(B)] * 3, [np.full(B, np.inf)] * 3)


def test_ratio_newton_certificate_agrees_with_one_grasp():
    """
    The batched certificate passes one grasp's certified ratio answers, fails perturbed ones.

    Two-way: ``_ratio_newton.certify`` on the active sets and points that the one-grasp
    ``_socp.certify`` passed; a ratio 1e-6 too low breaks stationarity and feasibility;
    ``strict_at`` agrees with ``_socp.strict_minimum`` member by member.
    """
    from grasp_friction_node import _ratio_newton as rn, _socp
    P, n, L = _infeasible_batch(np.random.default_rng(13), 40, 15.0)
    g = Grasp(P, n)
    cones = _batch_cones(g, L, 0.5)
    cones = _socp.Cones(cones.g, cones.G, cones.w, cones.lo,
                        [np.full(len(L), 15.0) / np.linalg.norm(
                            g.friction_affine(L)[0], axis=-1).max(axis=-1)] * 3)
    rows, xs, strict = [], [], []
    for j in range(len(L)):
        cj = _socp.cones_member(cones, j)
        rho, N, fin, pat = _socp.min_max_ratio(cj, _socp.SCALAR)[:4]
        if pat is None or any(el[0] not in (_socp.SURFACE, _socp.LOWER, _socp.UPPER)
                              for el in pat):
            continue
        rows.append((j, _socp.encode(pat)))
        xs.append(list(N) + [rho])
        strict.append(_socp.strict_minimum(cj, _socp.RATIO, pat, list(N) + [rho]))
    assert len(rows) >= 25 and 0 < sum(strict) < len(strict) + 1
    idx = np.array([r[0] for r in rows])
    codes = np.array([r[1] for r in rows])
    x = np.array(xs)
    sub = _socp.cones_subset(cones, idx)
    arrays = rn.stack(sub)
    S, Lm = rn.masks(codes, _socp._BIT)
    assert (rn.codes_of(S, Lm, _socp._BIT) == codes).all()
    assert rn.certify(*arrays, x, S, Lm)[0].all()
    low = x.copy()
    low[:, 3] *= 1 - 1e-6
    assert not rn.certify(*arrays, low, S, Lm)[0].any()
    got = rn.strict_at(sub, codes, x[:, :3], x[:, 3], _socp._BIT)
    assert (got == np.array(strict)).all()
    # Newton from a perturbed start comes back to the same point
    x1 = rn.newton(*arrays, x * (1 + 1e-6 * np.random.default_rng(1).normal(size=x.shape)),
                   S, Lm)
    np.testing.assert_allclose(x1, x, rtol=1e-9, atol=1e-12)


def test_unbounded_squeeze_token_on_a_limited_problem():
    """
    A token whose best effort was an unbounded squeeze, used where forces are limited.

    At ``s = 0`` (the squeeze's direction ``y``) a finger with an upper limit must have
    ``y_i = 0``; a review found the direction of another problem used as the start there:
    a ``ZeroDivisionError`` with every force limited, NaN best efforts instead of finite
    ones with some limited. Now such a hint is ignored: the answer is the cold one. Tokens
    come from the first grasps' own infeasible results, used on the others with 0 to 3
    fingers limited (the reviewer's case is the first grasp with every finger limited).
    """
    from grasp_friction_node import _socp
    P = np.array([[0.18452094243199849, 0.42710995606935664, -0.4366932480222861],
                  [-0.22040352169427194, -0.706626130794508, 0.24469706793841783],
                  [-0.5242555394918095, 0.3444444437354262, -0.7787901864378779]])
    n = np.array([[0.6307853823898175, -0.4927258230385848, 0.5994422946992319],
                  [-0.6307853823898175, 0.4927258230385848, -0.5994422946992319],
                  [-0.3392496847864769, -0.04364727324030375, 0.9396832268966826]])
    load = np.array([23.7250406702707, -23.19072468692284, -10.111685410533884,
                     -0.1573595606420259, 1.0621586769070208, -0.4699952734037746])
    mu, hi = 1.0634176000785511, [14.949184355180698, 2.1653122528615176, 6.138280881403916]
    y = (0.04621585723379996, 0.5914655892557599, 0.36231855351044023)
    tokens = [_Warm((), 'sum', None, ((_socp.ZERO, (0, 2), y),
                                      [math.inf] * 3 + [3.9398709608329714]))]
    Ps, ns, Ls = _infeasible_batch(np.random.default_rng(12), 30)
    for j in range(len(Ps)):
        r0 = min_normal_forces(Grasp(Ps[j], ns[j]), Ls[j], 0.5)
        if r0.warm_start.ratio and r0.warm_start.ratio[0][0] == _socp.ZERO:
            tokens.append(r0.warm_start)
    assert len(tokens) >= 4
    cases = [(Grasp(P, n), load, mu)] + [(Grasp(Ps[j], ns[j]), Ls[j], 0.5) for j in range(6)]
    limits = [hi, [math.inf, hi[1], hi[2]], [hi[0], math.inf, hi[2]], [hi[0], hi[1], math.inf],
              [math.inf, math.inf, hi[2]]]
    for g, ld, m in cases:
        for lim in limits:
            cold = min_normal_forces(g, ld, m, max_force=lim)
            for tok in tokens:
                hot = min_normal_forces(g, ld, m, max_force=lim, warm_start=tok)
                assert hot.status == cold.status
                np.testing.assert_allclose(hot.friction_use.max(), cold.friction_use.max(),
                                           rtol=1e-7)
                assert np.isfinite(hot.normal_forces).all() == \
                    np.isfinite(cold.normal_forces).all()


def test_unbounded_best_effort_warm_start():
    """
    One grasp: an infimum at an unbounded squeeze is certified, and warm starts reuse it.

    The ``s = 0`` problem does not depend on the load (only the sign of the certificate's
    ``sigma`` does): a drifting infeasible load starts from the previous direction and
    settles in one Newton step (it used to run the cold ratio iteration on every call,
    ~30 ms). Its least worst ratio equals the cold solve's, and ``required_mu`` too. (A
    degenerate optimum, a multiplier within the certificate's tolerance of zero, can miss
    the warm certificate and iterate. Where the infimum is not certified at all, the token
    keeps the direction and the iteration starts there.) Most of these infima are now
    found in closed form (:mod:`._plane`), cold and warm alike, to rounding.
    """
    from grasp_friction_node import _plane, _socp
    P, n, L = _infeasible_batch(np.random.default_rng(12), 60)
    cones = _batch_cones(Grasp(P, n), L, 0.5)
    warmed = fast = hints = closed = 0
    for j in range(len(P)):
        g = Grasp(P[j], n[j])
        r0 = min_normal_forces(g, L[j], 0.5)
        pat = r0.warm_start.ratio and r0.warm_start.ratio[0]
        if not pat or pat[0] != _socp.ZERO:
            continue
        if _plane.unbounded_infimum(_socp.cones_member(cones, j), _socp.SCALAR)[0]:
            # the closed form (no faces in the token): warm calls take it again, exact
            assert pat[1] is None
            closed += 1
            for q in range(1, 4):
                load = L[j] * (1 + 1e-3 * q)
                r1 = min_normal_forces(g, load, 0.5, warm_start=r0.warm_start)
                cold = min_normal_forces(g, load, 0.5)
                assert r1.status == cold.status == 'infeasible'
                assert np.isnan(r1.normal_forces).all()
                assert r1.required_mu == pytest.approx(cold.required_mu, rel=1e-12)
            continue
        if pat[1] is None:
            # not certified (a finger's force stays finite): the token keeps the direction,
            # and the next call's iteration starts there; as good as a cold start, to the
            # iteration's stop
            hints += 1
            load = L[j] * 1.001
            r1 = min_normal_forces(g, load, 0.5, warm_start=r0.warm_start)
            cold = min_normal_forces(g, load, 0.5)
            assert np.isnan(r1.normal_forces).all() and r1.status == 'infeasible'
            assert r1.required_mu <= cold.required_mu * (1 + 1e-8)
            assert r1.required_mu == pytest.approx(cold.required_mu, rel=1e-7)
            continue
        assert np.isnan(r0.normal_forces).all() and r0.best_effort
        ws = r0.warm_start
        for q in range(1, 6):
            load = L[j] * (1 + 1e-3 * q)
            r1 = min_normal_forces(g, load, 0.5, warm_start=ws)
            cold = min_normal_forces(g, load, 0.5)
            assert r1.status == cold.status == 'infeasible' and np.isnan(r1.normal_forces).all()
            fast += r1.iterations <= 2 < cold.iterations
            assert r1.required_mu == pytest.approx(cold.required_mu, rel=1e-10)
            ws = r1.warm_start
            warmed += 1
    # (16 closed forms, 2 certified directions warmed 5 times each, no hint left: the
    # closed form settles the 3 uncertified ones too, at an antipodal tie; before it, 10
    # certified directions and 3 hints)
    assert closed >= 15 and warmed >= 10 and fast >= 0.9 * warmed and hints == 0


def test_batch_best_efforts_with_limits_and_per_finger_mu_equal_one_grasp():
    """
    Batch and loop agree on best efforts with per-finger mu and both force limits.

    Worst ratios (the best effort's objective) agree to 1e-8 for every member; the totals
    (the tie-break among least-bad forces) to 1e-5, the widened tie-break's accuracy
    (``BEST_EFFORT_SLACK``), for all but a few, where the least-bad forces form a face
    that batch and loop leave at different points (docs/grip.md).
    """
    rng = np.random.default_rng(5)
    kinds = ('generic', 'parallel', 'infinity')
    rows = []
    while len(rows) < 60:
        p, nn = random_grasp(rng, kinds[len(rows) % 3], scale=0.1)
        g = Grasp(p, nn)
        load = -(rng.uniform(0.5, 2.0, size=3) @ g.nu) + rng.normal(size=6) * np.r_[
            2, 2, 2, 0.1, 0.1, 0.1]
        mu = rng.uniform(0.3, 1.0, 3) if rng.uniform() < 0.5 else np.full(3, rng.uniform(0.3, 1))
        lo, hi = rng.choice([0.0, 0.5]), rng.choice([math.inf, 20.0, 5.0])
        r = min_normal_forces(g, load, mu, min_force=lo, max_force=hi)
        if r.status == 'infeasible':
            rows.append((p, nn, load, mu, lo, hi, r))
    P, n, L, MU = (np.stack([r[k] for r in rows]) for k in range(4))
    LO = np.array([[r[4]] * 3 for r in rows])
    HI = np.array([[r[5]] * 3 for r in rows])
    rb = min_normal_forces(Grasp(P, n), L, MU, min_force=LO, max_force=HI)
    apart = 0
    for j, row in enumerate(rows):
        r1 = row[6]
        assert rb.status[j] == 'infeasible' and rb.best_effort[j]
        if np.isnan(r1.normal_forces).any():
            assert np.isnan(rb.normal_forces[j]).all()
            continue
        np.testing.assert_allclose(rb.friction_use[j].max(), r1.friction_use.max(), rtol=1e-8)
        assert (rb.normal_forces[j] >= LO[j] * (1 - 1e-9)).all()
        assert (rb.normal_forces[j] <= HI[j] * (1 + 1e-9)).all()
        apart += abs(rb.normal_forces[j].sum() / r1.normal_forces.sum() - 1) > 1e-5
    assert apart <= 2


def test_batched_polish_does_not_certify_a_plateau():
    """
    A near-homogeneous ratio problem: the polish must not settle on a plateau.

    A load ~1e-8 of ``min_force`` (found by a review): a blindly tried pattern, one cone at
    a ~0 multiplier, passed the certificate at 2.8 times the least worst ratio. Active
    cones must now carry a share of the multipliers; the batch equals the unpolished
    iteration and one grasp.
    """
    from grasp_friction_node import _socp
    g = [[-9.249318421713929e-09, 3.801329863842829e-09],
         [-1.8857426445495557e-09, -3.7792447524955336e-10],
         [8.448988943284345e-09, -1.7430345165204594e-09]]
    G = [[[1.8044668288849142, -1.382082443719492, 2.273061673170281],
          [-0.699367641820138, 0.6176066585037049, -1.015755630873541]],
         [[-0.45526475865683635, 0.0328803734914143, 0.2248140066811411],
          [-0.20344267276258926, 0.12168168944615618, 0.10046189942005335]],
         [[-1.3492020702280778, 1.3492020702280778, -2.4978756798514223],
          [1.1162175302935944, -1.1162175302935944, 0.49592496905754874]]]
    w, lo, hi = [0.5174202145174236] * 3, [0.0, 0.5139885987131156, 0.0], [math.inf] * 3
    one = _socp.min_max_ratio(_socp.Cones(g, G, w, lo, hi), _socp.SCALAR)[0]

    def rep(v):
        return np.full(40, v)
    cb = _socp.Cones([[rep(v) for v in gi] for gi in g],
                     [[[rep(v) for v in r] for r in Gi] for Gi in G],
                     [rep(v) for v in w], [rep(v) for v in lo], [rep(v) for v in hi])
    rho = _socp.min_max_ratio(cb, _socp.BATCH)[0]
    plain = _socp.min_max_ratio(cb, _socp.BATCH, polish=False)[0]
    np.testing.assert_allclose(rho, plain, rtol=1e-9)
    np.testing.assert_allclose(rho, one, rtol=1e-8)


def test_warm_best_effort_keeps_the_other_minimiser(monkeypatch):
    """
    A warm chain through infeasible spans where the least-bad point jumps between two.

    On the demo's tilted, shaken grasp (mu = 0.5, 100 N limit) the minimiser of the worst
    ratio jumps between two distant points from one wrench to the next (fingers 1 and 2 at
    the limit, or all three cones at the worst ratio). The token keeps the other one and
    tries it where the last one fails (before, those calls restarted the iteration: up to
    ~40 ms). Warm answers equal cold ones.
    """
    from grasp_friction_node import _socp
    from grasp_friction_node.scenario import generate
    sc = generate(duration=8.0, rate=100.0, contacts_rate=25.0, tilt_deg=50.0,
                  shake_accel=8.0)
    g = Grasp(sc.points, sc.normals)
    real = _socp.active_newton
    alt_hits = []

    def spy(cones, kind, pattern, x, tries, *args, **kwargs):
        out = real(cones, kind, pattern, x, tries, *args, **kwargs)
        if kind == _socp.RATIO and tries == 2:     # the second warm start
            alt_hits.append(out[0] is not None)
        return out
    monkeypatch.setattr(_socp, 'active_newton', spy)
    prev, checked = None, 0
    for w in sc.wrenches[320:380]:
        r = g.min_normal_forces(w, 0.5, max_force=100.0, warm_start=prev)
        prev = r.warm_start
        if r.status != 'infeasible':
            continue
        cold = g.min_normal_forces(w, 0.5, max_force=100.0)
        assert cold.status == 'infeasible' and r.best_effort
        np.testing.assert_allclose(r.friction_use.max(), cold.friction_use.max(), rtol=1e-9)
        np.testing.assert_allclose(r.normal_forces, cold.normal_forces, rtol=1e-6, atol=1e-6)
        checked += 1
    assert checked >= 10 and sum(alt_hits) >= 2


@pytest.mark.parametrize('hi', [math.inf, 15.0])
def test_ratio_walk_agrees_with_the_iteration(hi):
    """
    The cold walk of the ratio problem (one grasp) settles most problems, at the minimum.

    ``_socp.ratio_walk`` (damped Newton from the one-actuator point, then certified) against
    the Dinkelbach iteration it shortcuts (``min_max_ratio(polish=False)``, no walk), on the
    best-effort problems of infeasible grasps: where the walk certifies an answer, the two
    least worst ratios agree to 1e-9; it certifies most of them (measured: 29 of 34 finite
    ones without a limit, 29 of 45 with one); it never
    certifies an infimum that needs an unbounded squeeze (it fails there, and the iteration
    decides). Force limits join its active set where it runs into them.
    """
    from grasp_friction_node import _socp
    P, n, L = _infeasible_batch(np.random.default_rng(21), 45, hi)
    g = Grasp(P, n)
    cones = _batch_cones(g, L, 0.5)
    if hi < math.inf:
        F0 = np.linalg.norm(g.friction_affine(L)[0], axis=-1).max(axis=-1)
        cones = _socp.Cones(cones.g, cones.G, cones.w, cones.lo, [hi / F0] * 3)
    settled = finite = 0
    limits = False
    for j in range(len(L)):
        cj = _socp.cones_member(cones, j)
        rho, N, fin, pat = _socp.min_max_ratio(cj, _socp.SCALAR, polish=False)[:4]
        t = _socp.min_max_ratio_1d(cj, _socp.SCALAR)[1]
        start = [t] * 3 if 0 < t < math.inf else _socp.start_point(cj, _socp.SUM, _socp.SCALAR)
        wpat, x, its = _socp.ratio_walk(cj, start, 60)
        finite += bool(fin)
        if wpat is None:
            continue
        assert fin, 'the walk certified a finite point where the infimum is at infinity'
        settled += 1
        np.testing.assert_allclose(x[3], rho, rtol=1e-9)
        assert max(_socp.ratios(cj, x[:3], _socp.SCALAR)) <= x[3] * (1 + 1e-9)
        assert all(cj.lo[i] - 1e-9 <= x[i] <= cj.hi[i] * (1 + 1e-9) for i in range(3))
        limits |= any(el[0] == _socp.UPPER for el in wpat)
    assert finite >= 25 and settled >= 0.6 * finite
    assert limits == (hi < math.inf)


def test_curve_step_is_the_generic_curve_step():
    """
    The walk's unrolled steps equal the generic ones built from ``_socp``'s parts.

    Random points near the curve, with given and with least-squares multipliers, on three
    cones and on cones mixed with force limits: the step back to the curve plus the Newton
    step along it (the Hessian of the Lagrangian with its ``rho`` cross terms) and the new
    multipliers, to 1e-9 relative. Where the model along the curve is not convex either
    way, the unrolled step goes downhill by a fixed length instead (not compared). On four
    rows (a vertex) the step solves the active constraints, and the multipliers
    ``R^T lam = -e_rho``.
    """
    from grasp_friction_node import _socp
    S_, U_, L_ = _socp.SURFACE, _socp.UPPER, _socp.LOWER
    patterns = [_socp._SURF3, ((S_, 0), (S_, 2), (U_, 1)), ((S_, 1), (L_, 0), (S_, 2)),
                ((S_, 0), (U_, 1), (U_, 2))]
    rng = np.random.default_rng(31)
    P, n, L = _infeasible_batch(rng, 12)
    cones = _batch_cones(Grasp(P, n), L, 0.5)
    compared = 0
    for j in range(len(L)):
        c0 = _socp.cones_member(cones, j)
        cj = _socp.Cones(c0.g, c0.G, c0.w, [0.3] * 3, [1.5] * 3)
        for k in range(20):
            pattern = patterns[k % 4]
            N = list(rng.uniform(0.2, 2.0, size=3))
            x = N + [max(_socp.ratios(cj, N, _socp.SCALAR)) * rng.uniform(0.9, 1.1)]
            vertex = pattern + ((U_, 0),)
            f = cj.friction(x)
            rows = _socp._evaluate(cj, _socp.RATIO, vertex, x, f, _socp.SCALAR)[:2]
            if k % 4 < 2:
                got_dx, got_lam = _socp._vertex_step(_socp._cone_lists(cj), x, vertex,
                                                     cj.lo, cj.hi)
                np.testing.assert_allclose(got_dx, np.linalg.solve(rows[0], -np.array(rows[1])),
                                           rtol=1e-9, atol=1e-12)
                np.testing.assert_allclose(got_lam, np.linalg.solve(np.array(rows[0]).T,
                                                                    [0, 0, 0, -1.0]),
                                           rtol=1e-9, atol=1e-12)
            for lam in (None, list(rng.uniform(0.1, 1.0, size=3))):
                f = cj.friction(x)
                rows, res, surf = _socp._evaluate(cj, _socp.RATIO, pattern, x, f,
                                                  _socp.SCALAR)
                lm = _socp._multipliers(rows, _socp._E_RHO, _socp.SCALAR) if lam is None \
                    else lam
                z = _socp._null(rows, 4)
                Hz = _socp._hess_vec(cj, _socp.RATIO, surf, lm, z)
                if not _socp._dot(z, Hz) > 0.0:
                    continue
                y = _socp._gram_solve(rows, [-r for r in res], _socp.SCALAR)
                p = [sum(rows[k][i] * y[k] for k in range(3)) for i in range(4)]
                Hp = _socp._hess_vec(cj, _socp.RATIO, surf, lm, p)
                alpha = -(z[3] + _socp._dot(z, Hp)) / _socp._dot(z, Hz)
                dx = [p[i] + alpha * z[i] for i in range(4)]
                e = [_socp._E_RHO[i] + Hp[i] + alpha * Hz[i] for i in range(4)]
                lam1 = [-v for v in _socp._gram_solve(rows, [_socp._dot(rw, e) for rw in rows],
                                                      _socp.SCALAR)]
                got_dx, got_lam = _socp._curve_step(_socp._cone_lists(cj), x, lam, pattern,
                                                    cj.lo, cj.hi)
                np.testing.assert_allclose(got_dx, dx, rtol=1e-9, atol=1e-9 * max(map(abs, dx)))
                np.testing.assert_allclose(got_lam, lam1, rtol=1e-9,
                                           atol=1e-9 * max(map(abs, lam1)))
                compared += 1
    assert compared >= 200


def test_cold_ratio_with_the_walk_equals_the_iteration():
    """
    ``min_max_ratio`` with its cold walk equals the Dinkelbach iteration alone.

    One grasp, per-finger ``mu``, ``min_force`` > 0 (lower limits the walk runs into) and a
    finite ``max_force``: the least worst ratios agree to 1e-9 and so does finiteness; a
    certified finite answer of the walk is never where the iteration found an infimum at an
    unbounded squeeze (the review's case: a multiplier of -6e-10 at forces ~2.5e4 had passed
    the certificate, whose sign test is now relative to ``1 / |N|`` as its other rows).
    """
    from grasp_friction_node import _socp
    rng = np.random.default_rng(41)
    P, n, L = _infeasible_batch(rng, 30)
    g = Grasp(P, n)
    base = _batch_cones(g, L, 0.5)
    F0 = np.linalg.norm(g.friction_affine(L)[0], axis=-1).max(axis=-1)
    mu = rng.uniform(0.3, 0.8, size=(len(L), 3))
    for lo, hi in ((0.5, math.inf), (0.5, 15.0), (0.0, 15.0)):
        cones = _socp.Cones(base.g, base.G, [mu[:, i] for i in range(3)],
                            [lo / F0] * 3, [hi / F0] * 3)
        for j in range(len(L)):
            cj = _socp.cones_member(cones, j)
            a = _socp.min_max_ratio(cj, _socp.SCALAR)
            b = _socp.min_max_ratio(cj, _socp.SCALAR, polish=False)
            np.testing.assert_allclose(a[0], b[0], rtol=1e-8)
            assert a[2] == b[2]
    # the review's case: lower limits far above the load's scale, no upper limit
    c = _socp.Cones(
        [[-0.1837700741541939, -0.15692902229305297], [-0.4611905570735463, 0.4529275940701271],
         [0.8112318314032508, -0.58472464948737]],
        [[[0.8538421024882894, 0.06093958291185003, -0.4578031510234034],
          [0.45224407485815615, 0.03693721971960257, -0.2774875502862982]],
         [[1.4464550021502884, -3.432693917235643, -1.6544715272326163],
          [-1.4353170477261403, 1.363329770564064, 1.6417318094819964]],
         [[-2.4637699335908674, 3.266554635661214, 2.0276814841264503],
          [1.39736335517471, -1.8526745063798828, -1.6995575209475755]]],
        [0.9531682935058814, 0.12850536957680267, 0.37359756212453477],
        [3440.659484132358] * 3, [math.inf] * 3)
    assert _socp._walk_cold(c, None)[0] is None
    rho, _, finite, pat = _socp.min_max_ratio(c, _socp.SCALAR)[:4]
    assert not finite and pat[0] == _socp.ZERO


def _worst_use(r, mu):
    """Worst friction use of a best effort; at an unbounded squeeze, its infimum."""
    if np.isfinite(r.normal_forces).all():
        return float(np.max(r.friction_use))
    return float(r.required_mu) / mu


def test_best_effort_with_a_huge_force_limit_is_least_bad():
    """
    A larger ``max_force`` can only help: the least worst friction use falls with it.

    A box contains every smaller one, so the best effort's worst use is non-increasing in
    the limit, down to the infimum without one. A limit beyond ``CAP`` times the load's
    scale counts as none for the solvers; where the least-bad command then lies at an
    unbounded squeeze, they were run at the limit's own scale and lost their way: the
    audit's L (``min_force`` 50 N on a load of 0.03 N, ``mu = 0.158``) got 2.96 with
    ``max_force = 1e9`` against 1.944 with 1e7 or 1e12, and 87 of 146 such loads here
    broke the order, by up to 90 times. Now that squeeze scaled to the limits and the
    answer at the solvers' largest scale are candidates too, the least bad kept.
    """
    P = np.array([[0.04973590943383618, 0.00513218401747688, 0.00580000443961018],
                  [-0.03979885717456264, 0.03026633389756288, 0.00080189112058767],
                  [-0.02779695988487865, -0.04156114797690804, 0.00077685139540093]])
    n = np.array([[-0.9428588986948243, -0.330592089040281, 0.04154476881589093],
                  [0.8910926189373997, -0.4430710542279734, 0.09819361170971524],
                  [0.11288436363348818, 0.9926840567631767, -0.04284254772144871]])
    load = np.array([-0.025071220624436005, 0.017983438283276938, 0.006302486781470034,
                     0.0002055866865248824, -6.292350324137448e-05, -0.00018011531455021552])
    mu = 0.1579013015892971
    g = Grasp(P, n)
    r = min_normal_forces(g, load, mu, min_force=50.0, max_force=1e9)
    assert r.status == 'infeasible' and r.best_effort
    check_solution(g, load, r, np.inf, 1.0, 50.0, 1e9)        # (equilibrium and limits)
    inf = min_normal_forces(g, load, mu, min_force=50.0)
    assert _worst_use(r, mu) == pytest.approx(_worst_use(inf, mu), rel=1e-8)
    assert r.required_mu == pytest.approx(inf.required_mu, rel=1e-8)
    rng = np.random.default_rng(5)
    checked = 0
    for b in range(60):
        P, n = random_grasp(rng, ('generic', 'parallel', 'infinity')[b % 3], scale=0.05)
        g = Grasp(P, n)
        load = rng.normal(size=6) * np.r_[0.03, 0.03, 0.03, 3e-4, 3e-4, 3e-4]
        mu = rng.uniform(0.1, 0.4)
        res = [min_normal_forces(g, load, mu, min_force=50.0, max_force=hi)
               for hi in (1e7, 1e9, 1e12, math.inf)]
        if res[1].status != 'infeasible':
            continue            # (held with the limit: the order holds trivially)
        w = [_worst_use(r, mu) for r in res]
        assert w[1] <= w[0] * (1 + 1e-6) and w[2] <= w[1] * (1 + 1e-6), (b, w)
        assert w[3] <= w[2] * (1 + 1e-6), (b, w)
        checked += 1
    assert checked >= 50


def test_huge_force_limit_on_a_thin_cone_and_per_finger_mu():
    """
    The same order with a thin cone (``'max'``) and ``required_mu`` with per-finger mu.

    A review's cases (session 12): a thin cone (``mu / s`` = 0.077) with ``'max'`` got
    (50, 50, 50) N at a worst use of 78.85 with ``max_force`` 1e8 to 1e10, against 2.356
    with 3e7 or 1e11 (the thin path skipped the candidates); and with per-finger mu the
    infeasible load's ``required_mu`` was 6.33 at 1e10 and 1e11 (the ratio solved at the
    limit's own scale), while a common mu of 0.88 holds it within the same limit and
    with no limit it is 0.874. ``required_mu`` is now solved with such a limit lowered to
    the solvers' scale: it cannot rise with the limit.
    """
    P = np.array([[-0.020912247088876894, 0.004117193176674921, -0.017473928835277135],
                  [0.025449044713559257, 0.0027378683418417963, 0.009481883069330788],
                  [-0.011240365369091829, 0.0013206561826596276, 0.048702259224973586]])
    n = np.array([[0.9180293652951673, -0.2784047919110238, 0.28233465302143074],
                  [-0.9180293652951673, 0.2784047919110238, -0.28233465302143074],
                  [0.9031068236443899, -0.16166986713171294, 0.39782020957783826]])
    load = np.array([0.1355623586696745, 0.024294764455606004, 0.11977484799977729,
                     -0.0005168633057697335, 0.0016626435400463292, 0.00132204485892257])
    g = Grasp(P, n)
    mu, s = 0.11488859897746945, 1.5
    w = []
    for hi in (3e7, 1e8, 1e9, 1e10, 1e11):
        r = min_normal_forces(g, load, mu, safety_factor=s, min_force=50.0, max_force=hi,
                              objective='max')
        assert r.status == 'infeasible'
        check_solution(g, load, r, np.inf, 1.0, 50.0, hi)
        w.append(_worst_use(r, mu))
    np.testing.assert_allclose(w, w[0], rtol=1e-6)
    P = np.array([[-0.0008813965397140843, 0.037516074401286695, -0.016169651442904463],
                  [0.0025662067705005593, 0.042840643276316454, -0.011258419855826164],
                  [-0.027485935487907565, -0.0010683198333331003, -0.0013551687611561688]])
    n = np.array([[0.11041127338342024, 0.4947188684586733, 0.8620107840977522],
                  [-0.8467284709823616, -0.515130131377133, -0.13301069195839005],
                  [0.7496947253321767, -0.035624410341436465, 0.660824273310944]])
    load = np.array([0.20256238702557564, 0.0424440212278386, -0.009167522831104518,
                     0.0007738930207278796, 0.0029466993945976836, 0.0012157110933063704])
    mu = [0.2753844733410937, 0.30533851205072327, 0.4043968450414003]
    g = Grasp(P, n)
    free = min_normal_forces(g, load, mu, min_force=50.0).required_mu
    for hi in (1e9, 1e10, 1e11, 1e12):
        r = min_normal_forces(g, load, mu, min_force=50.0, max_force=hi)
        held = min_normal_forces(g, load, 0.88, min_force=50.0, max_force=hi)
        assert r.status == 'infeasible' and held.status == 'optimal'
        assert free <= r.required_mu * (1 + 1e-9) and r.required_mu <= 0.88
        assert r.required_mu == pytest.approx(free, rel=1e-5)


def _max_cases(seed, count):
    """Grasps of the three kinds with loads they hold, and their scaled cones (floats)."""
    from grasp_friction_node import _socp, grip
    rng = np.random.default_rng(seed)
    out = []
    for b in range(count):
        P, n, load = random_case(rng, ('generic', 'parallel', 'infinity')[b % 3])
        g = Grasp(P, n)
        A, Gf = g._tangent_affine()[:2]
        gf = grip._load_friction(A, load.tolist())
        F0 = max(math.hypot(gf[2 * i], gf[2 * i + 1]) for i in range(3))
        mu = rng.uniform(0.4, 1.4, size=3).tolist()
        cones = grip._cones_of([v / F0 for v in gf], Gf, mu, [0.0] * 3, [math.inf] * 3)
        out.append((g, load, mu, cones, _socp.solve_scalar(cones, _socp.MAX)))
    return out


def test_max_newton_is_the_generic_first_stage():
    """
    The unrolled ``'max'`` Newton (the warm path) finds what the generic solver does.

    Two-way, on the first stage's certified vertices (four rows) and edges (three): from a
    start 0.5 % off, ``max_newton`` converges to the same point (1e-12) and calls it
    strict exactly where ``strict_minimum`` does, or (rarely) certifies nothing: one cone
    here meets the line ``N = t 1`` twice, 1 % apart, and from 2 % off Newton went to the
    other point, whose multiplier is negative. On the same pattern with one cone swapped
    for another (a wrong active set) it certifies nothing but the same optimum.
    """
    from grasp_friction_node import _socp
    rng = np.random.default_rng(7)
    checked = {3: 0, 4: 0}
    wrong = settled = 0
    for g, load, mu, cones, (x, pat, _) in _max_cases(41, 150):
        if pat is None or len(pat) not in (3, 4) or any(el[0] == _socp.APEX for el in pat):
            continue
        checked[len(pat)] += 1
        start = [v * (1 + 0.005 * rng.uniform(-1, 1)) for v in x]
        out = _socp.max_newton(cones, pat, start)
        if out is not None:
            settled += 1
            np.testing.assert_allclose(out[0], x, rtol=1e-12, atol=1e-12)
            assert out[1] == _socp.strict_minimum(cones, _socp.MAX, pat, x)
        surf = [el[1] for el in pat if el[0] == _socp.SURFACE]
        for other in set(range(3)) - set(surf):
            bad = tuple((_socp.SURFACE, other) if el == (_socp.SURFACE, surf[0]) else el
                        for el in pat)
            got = _socp.max_newton(cones, bad, start)
            wrong += got is None
            assert got is None or np.allclose(got[0], x, rtol=1e-9, atol=1e-9)
    assert checked[3] >= 20 and checked[4] >= 20 and wrong >= 40, (checked, wrong)
    assert settled >= 0.95 * (checked[3] + checked[4])


def test_strict_batch_agrees_with_strict_minimum():
    """
    ``strict_batch`` (skipping ``'max'``'s second stage) is ``strict_minimum``, member-wise.

    On the certified first stages of ``'max'`` (vertices: the multipliers and rank decide)
    and on the least totals of ``'sum'`` (edges too: the Hessian on the null space
    decides), at the default tolerance and at one between the members' least multipliers,
    so that both answers occur.
    """
    from grasp_friction_node import _socp

    def stack(cs, get):
        return np.array([get(c) for c in cs], dtype=float)
    cases = _max_cases(43, 120)
    seen = {True: 0, False: 0}
    for kind in (_socp.MAX, _socp.SUM):
        groups = {}
        for g, load, mu, cones, first in cases:
            x, pat, _ = first if kind == _socp.MAX else _socp.solve_scalar(cones, kind)
            if pat is not None:
                groups.setdefault(_socp.encode(pat), []).append((cones, list(x), pat))
        for code, members in groups.items():
            cs = [m[0] for m in members]
            batch = _socp.Cones(
                [[stack(cs, lambda c, i=i, a=a: c.g[i][a]) for a in range(2)]
                 for i in range(3)],
                [[[stack(cs, lambda c, i=i, a=a, j=j: c.G[i][a][j]) for j in range(3)]
                  for a in range(2)] for i in range(3)],
                [stack(cs, lambda c, i=i: c.w[i]) for i in range(3)],
                [stack(cs, lambda c, i=i: c.lo[i]) for i in range(3)],
                [stack(cs, lambda c, i=i: c.hi[i]) for i in range(3)])
            X = [np.array([m[1][j] for m in members]) for j in range(len(members[0][1]))]
            lam = [min(_socp._multipliers(*_socp._evaluate(c, kind, p, x, c.friction(x),
                                                           _socp.SCALAR)[:1],
                                          _socp._C[kind], _socp.SCALAR))
                   for c, x, p in members]
            for tol in (1e-7, float(np.median(lam))):
                got = _socp.strict_batch(batch, kind, code, X, tol=tol)
                for k, (cones, x, pat) in enumerate(members):
                    want = _socp.strict_minimum(cones, kind, pat, x, tol=tol)
                    assert bool(got[k]) == want, (kind, pat, k, tol)
                    seen[want] += 1
    assert seen[True] >= 100 and seen[False] >= 30, seen


def test_warm_max_on_a_strict_vertex_is_the_cold_answer():
    """
    ``'max'`` warm-started on a drifting load: the unrolled Newton, the cold answer.

    Where the first stage's optimum is a strict minimum it is the answer (no second stage:
    the least-largest commands are that point alone), so warm and cold agree in all three
    forces to 1e-10, and the warm call is a few Newton steps (since session 13; before,
    ~180 interior-point and Newton iterations, the second stage's included, ~9 ms).
    """
    rng = np.random.default_rng(8)
    steps = []
    for _ in range(6):
        P, n, load = random_case(rng, 'generic')
        g = Grasp(P, n)
        drift = rng.normal(size=6) * np.r_[1.0, 1.0, 1.0, 0.05, 0.05, 0.05] * 2e-3
        warm = min_normal_forces(g, load, 1.2, objective='max').warm_start
        for k in range(1, 30):
            ld = load + k * drift
            cold = min_normal_forces(g, ld, 1.2, objective='max')
            hot = min_normal_forces(g, ld, 1.2, objective='max', warm_start=warm)
            warm = hot.warm_start
            assert hot.status == cold.status
            pat = warm.main[0] if warm.main is not None else None
            if cold.status != 'optimal' or pat is None or len(pat) not in (3, 4):
                continue
            np.testing.assert_allclose(hot.normal_forces, cold.normal_forces, rtol=1e-10)
            steps.append(hot.iterations)
    assert len(steps) >= 60
    assert np.median(steps) <= 4 and max(steps) <= 10


def test_max_of_a_symmetric_grasp_needs_no_second_stage(monkeypatch):
    """
    The paper's cylinder under its weight: ``'max'`` is the least total, without stage 2.

    Every cone and every top row is active at ``N = (10/3)/mu 1`` (six rows for four
    unknowns: the multipliers are not unique, so no strict minimum). The least total of
    all has its largest force at the least largest, so it lies in stage 2's set and is
    least on a larger one: the answer (since session 13; stage 2 on that set without
    interior had run the interior point, cold and warm). Each finger's cone alone also
    needs ``(10/3)/mu`` (``_walk.least_largest_alone``), which settles it first; with that
    path off, the least total settles it.
    """
    from grasp_friction_node import _socp, grip
    g = cylinder()
    seen = []
    real = _socp.solve_scalar

    def spy(cones, kind, **kw):
        seen.append((kind, max(cones.hi)))
        return real(cones, kind, **kw)
    monkeypatch.setattr(_socp, 'solve_scalar', spy)
    for alone in (True, False):
        if not alone:
            monkeypatch.setattr(grip, '_max_alone', lambda cones, first=0: None)
        warm = None
        for k in range(5):
            load = [0.0, 0.0, -10.0 * (1 + 0.01 * k), 0.0, 0.0, 0.0]
            r = min_normal_forces(g, load, 0.5, objective='max', warm_start=warm)
            warm = r.warm_start
            np.testing.assert_allclose(r.normal_forces, 10.0 * (1 + 0.01 * k) / 3 / 0.5,
                                       rtol=1e-12)
        # no stage 2 (a 'sum' with the upper limits at the least largest force)
        assert all(hi == math.inf for _, hi in seen), seen
        assert (len(seen) > 0) == (not alone), seen


def test_cone_on_a_line_is_the_sampled_interval():
    """
    ``_walk._cone_on_line``: the ``tau`` with ``|A + B tau| <= C + D tau``, two-way.

    Random 2-vectors ``A``, ``B`` and scalars ``C``, ``D`` (bounded intervals, rays, the
    whole line, empty): every sampled ``tau`` inside the returned interval satisfies the
    cone to rounding, every one outside by more than 1e-9 violates it, and a finite end
    is on the cone's surface.
    """
    from grasp_friction_node._walk import _cone_on_line
    rng = np.random.default_rng(23)
    kinds = set()
    for _ in range(400):
        A, B = rng.normal(size=2), rng.normal(size=2) * rng.choice([0.0, 0.3, 1.0, 3.0])
        C, D = rng.normal(), rng.normal() * rng.choice([0.0, 0.5, 1.0, 3.0])
        iv = _cone_on_line(list(A), list(B), C, D)
        taus = np.concatenate([rng.normal(size=200) * 5, np.linspace(-20, 20, 401)])
        slack = C + D * taus - np.hypot(A[0] + B[0] * taus, A[1] + B[1] * taus)
        if iv is None:
            kinds.add('empty')
            assert (slack < 1e-9).all()
            continue
        lo, hi = iv
        kinds.add((math.isfinite(lo), math.isfinite(hi)))
        inside = (taus >= lo) & (taus <= hi)
        assert (slack[inside] >= -1e-9 * (1 + np.abs(taus[inside]))).all()
        far = (taus < lo - 1e-6) | (taus > hi + 1e-6)
        assert (slack[far] < 0).all()
        for end in (lo, hi):
            if math.isfinite(end):
                v = C + D * end - math.hypot(A[0] + B[0] * end, A[1] + B[1] * end)
                assert abs(v) <= 1e-9 * (1 + abs(end) * (np.abs(B).max() + abs(D)) + abs(C))
    assert {'empty', (True, True), (True, False), (False, True)} <= kinds, kinds


def test_max_batch_member_with_an_uncertified_first_stage_equals_one_grasp():
    """
    A near-symmetric cylinder (a review's case 1267): batch and one grasp, the same forces.

    One grasp certifies a strict first-stage vertex (multipliers 1.5e-7 and 1.8e-7, just
    above the test's 1e-7); the batch's first stage is uncertified there, and its stage 2,
    relaxed, had given a total 1.1e-6 lower at a largest force 1.8e-12 higher (after
    session 13's first change: before it, both ran stage 2 relaxed). Such members now go
    one by one.
    """
    P = np.array([[0.99999999999978928, 6.4925534516723817e-07, -4.2074340183376295e-07],
                  [-0.50000051235830478, 0.86602510797403132, 1.9505728492583453e-08],
                  [-0.49999876328680487, -0.86602611779995742, -5.5748853937224906e-07]])
    n = np.array([[-0.99999999999384459, -8.6265286857716660e-07, 3.4009804895094505e-06],
                  [0.49999984264555641, -0.86602549463304990, -3.1256338859545834e-10],
                  [0.49999882912726623, 0.86602607978645940, 1.0294535192478663e-06]])
    load = np.array([1.2059496718711561e-06, 1.3085175411570067e-06, -9.9999979268174979,
                     4.2633984582496532e-07, 1.8079555743660801e-07, 5.8620857825347300e-07])
    one = min_normal_forces(Grasp(P, n), load, 1.2, objective='max')
    batch = min_normal_forces(Grasp(np.stack([P, P]), np.stack([n, n])),
                              np.stack([load, load]), 1.2, objective='max')
    assert one.status == 'optimal' and (batch.status == 'optimal').all()
    np.testing.assert_allclose(batch.normal_forces, [one.normal_forces] * 2, rtol=1e-12)


def test_max_token_of_the_closed_form_is_not_an_infeasible_ones():
    """
    A warm ``'max'`` after a closed-form answer (one cone alone) stays on that path.

    The closed form's token carries its pattern (that finger's cone and top row); without
    one it read as an infeasible load's token once ``required_mu`` had been read (the
    node's diagnostics do, once a second), and every later call solved the min-max ratio
    first: the node's CPU per message rose by half with ``objective: max``.
    """
    g = cylinder()
    load = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
    r = min_normal_forces(g, load, 0.5, objective='max')
    assert r.iterations == 0 and r.warm_start.main is not None
    assert r.required_mu == 0.0
    for k in range(1, 4):
        r = min_normal_forces(g, load * (1 + 0.01 * k), 0.5, objective='max',
                              warm_start=r.warm_start)
        assert r.status == 'optimal' and r.iterations == 0
        np.testing.assert_allclose(r.normal_forces, 10 * (1 + 0.01 * k) / 3 / 0.5,
                                   rtol=1e-12)
        r.required_mu


def test_ray_start_stays_in_the_box_and_never_worsens():
    # the batched ratio iteration starts at the best ray N = t d (a closed form per ray);
    # a ray that misses the box had given a start beyond max_force, from which the
    # iteration ended up to 21 % worse than one grasp's best effort (the demo's motion)
    from grasp_friction_node import _socp
    P, n, L = _infeasible_batch(np.random.default_rng(21), 40, hi=3.0)
    cones = _batch_cones(Grasp(P, n), L, 0.5)
    B = len(L)
    F0 = np.linalg.norm(Grasp(P, n).friction_affine(L)[0], axis=-1).max(axis=-1)
    lo = [np.full(B, 1.0) / F0] * 3
    hi = [np.full(B, 3.0) / F0] * 3
    c = _socp.Cones(cones.g, cones.G, [np.full(B, 0.5)] * 3, lo, hi)
    N0 = [np.clip(v, a, b) for v, a, b in zip(_socp.start_point(c, _socp.SUM, _socp.BATCH),
                                              lo, hi)]
    N = _socp._ray_start(c, N0)
    for i in range(3):
        assert (N[i] >= lo[i]).all() and (N[i] <= hi[i]).all()
    q0 = np.max(_socp.ratios(c, N0, _socp.BATCH), axis=0)
    q = np.max(_socp.ratios(c, N, _socp.BATCH), axis=0)
    assert (q <= q0).all() and (q < q0).any()
    # some rays do miss the box here
    misses = 0
    for d in _socp.RAY_DIRECTIONS:
        L_ = np.max([lo[i] / d[i] for i in range(3)], axis=0)
        U_ = np.min([hi[i] / d[i] for i in range(3)], axis=0)
        misses += int((L_ > U_).sum())
    assert misses > 0


def _batch_ipm_problems(call, fast_path=True):
    """Run ``call()``; return the batched interior point's problems ``(prob, x0, kw)``."""
    from grasp_friction_node import _socp
    caught = []
    real, real_fast = _socp.ipm, _socp._fast_batch

    def spy(prob, x0, ops, **kw):
        if ops is _socp.BATCH:
            caught.append((prob, x0, kw))
        return real(prob, x0, ops, **kw)
    _socp.ipm = spy
    if not fast_path:
        _socp._fast_batch = _no_fast_path
    try:
        call()
    finally:
        _socp.ipm, _socp._fast_batch = real, real_fast
    return caught


def test_stacked_interior_point_follows_the_scalar_one():
    """
    The batch's interior point (``_ipm_batch``, stacked arrays) runs the method of one grasp's.

    ``_socp.ipm`` on floats and ``_ipm_batch.ipm`` share only the Cholesky helpers: the
    same start, scaling, predictor-corrector, refinement and stopping rules written
    twice. On the ratio iteration's sub-problems of a batch of best efforts (with and
    without force limits) and on the least-force problem (without linear rows), member
    by member, where the batch converges the two take the same number of iterations
    (rounding may move a member across the tolerance by one) and reach the same point.
    """
    from grasp_friction_node import _socp
    caught = []
    for hi in (math.inf, 15.0):
        P, n, L = _infeasible_batch(np.random.default_rng(21), 30, hi)
        caught += _batch_ipm_problems(lambda: min_normal_forces(Grasp(P, n), L, 0.5,
                                                                max_force=hi))
    assert len(caught) >= 4
    # and the least-force problem itself (no linear rows without force limits), the fast
    # path off so that the general interior point solves every member
    rng = np.random.default_rng(22)
    cases = [random_case(rng, kind) for kind in ('generic', 'parallel', 'infinity') * 8]
    P, n, L = (np.stack([c[k] for c in cases]) for k in range(3))
    rowless = _batch_ipm_problems(lambda: min_normal_forces(Grasp(P, n), L, 1.0),
                                  fast_path=False)
    assert any(not c[0].D for c in rowless)
    caught += rowless

    def member(c, j):
        if isinstance(c, list):
            return [member(v, j) for v in c]
        return float(c[j]) if isinstance(c, np.ndarray) and c.ndim else float(c)
    compared = same_its = converged = 0
    for prob, x0, kw in caught:
        x, Z, Zl, Sl, err, its = _socp.ipm(prob, x0, _socp.BATCH, **kw)
        for j in range(len(err)):
            pj = _socp.ConicProblem(prob.c, *(member(getattr(prob, k), j)
                                              for k in ('a', 'al', 'B', 'be', 'D', 'de')))
            x1, _, _, _, err1, its1 = _socp.ipm(pj, member(x0, j), _socp.SCALAR, **kw)
            if err[j] > kw['tol']:
                # (an infeasible sub-problem: the batch stops at a Farkas ray, one grasp
                # runs to its limit)
                continue
            converged += 1
            same_its += abs(its1 - its[j]) <= 1
            if err1 <= kw['tol']:
                compared += 1
                scale = max(1.0, max(abs(v) for v in x1))
                xj = [v[j] for v in x]
                assert max(abs(a - b) for a, b in zip(xj, x1)) <= 1e-6 * scale
    total = sum(np.size(c[1][0]) for c in caught)
    assert converged >= 0.5 * total and compared >= 0.95 * converged
    assert same_its >= 0.95 * converged


def test_batch_of_one_interior_point_in_floats_keeps_the_batch_rules():
    """
    A batch of one member runs the batch's interior point in floats (``_socp._ipm_one``).

    One grasp's path retries the batch's method on a batch of one (``_main_as_batch``),
    where arrays of one element cost ~10 times floats. The float run keeps the batch's
    rules (a Farkas ray stops a member, the last iterate is returned unless it improved on
    the best): on the ratio steps and least-force problems of a batch, each member alone
    gives the stacked arrays' verdict and, where it converges, their iteration count (to
    one) and point. (Where it does not, the two stop at different iterations: a
    breakdown's iterates are rounding noise.)
    """
    from grasp_friction_node import _ipm_batch, _socp
    P, n, L = _infeasible_batch(np.random.default_rng(23), 20, 15.0)
    rng = np.random.default_rng(24)
    cases = [random_case(rng, kind) for kind in ('generic', 'parallel', 'infinity') * 6]
    caught = _batch_ipm_problems(
        lambda: min_normal_forces(Grasp(P, n), L, 0.5, max_force=15.0))
    caught += _batch_ipm_problems(
        lambda: min_normal_forces(Grasp(*(np.stack([c[k] for c in cases]) for k in range(2))),
                                  np.stack([c[2] for c in cases]), 1.0), fast_path=False)

    def member(c, j):
        if isinstance(c, list):
            return [member(v, j) for v in c]
        return c[j:j + 1] if isinstance(c, np.ndarray) and c.ndim else c
    total = stopped = 0
    for prob, x0, kw in caught:
        for j in range(np.size(x0[0])):
            pj = _socp.ConicProblem(prob.c, *(member(getattr(prob, k), j)
                                              for k in ('a', 'al', 'B', 'be', 'D', 'de')))
            xj = member(list(x0), j)
            x1, _, _, _, err1, its1 = _socp.ipm(pj, xj, _socp.BATCH, **kw)
            x2, _, _, _, err2, its2 = _ipm_batch.ipm(pj, xj, kw['tol'], kw['max_iter'])
            total += 1
            assert (err1[0] <= kw['tol']) == (err2[0] <= kw['tol'])
            if err1[0] <= kw['tol']:
                assert abs(int(its1[0]) - int(its2[0])) <= 1
                scale = max(1.0, max(abs(float(v[0])) for v in x2))
                assert max(abs(float(a[0] - b[0])) for a, b in zip(x1, x2)) <= 1e-9 * scale
            else:
                # both stop early (a Farkas ray, a breakdown) or both run to the limit
                stopped += int(its2[0]) < kw['max_iter']
                assert (its1[0] < kw['max_iter']) == (its2[0] < kw['max_iter'])
    assert total >= 80 and stopped >= 1
