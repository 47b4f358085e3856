"""
Minimum normal forces against an independent oracle: CVXPY + Clarabel, full formulation.

The oracle knows nothing of the decomposition: nine unknowns (a contact force
``c_i in R^3`` per finger), the six equilibrium equations
``load + sum_i (c_i; p_i x c_i) = 0``, the three exact cones
``|c_i - (c_i.n_i) n_i| <= (mu_i / s) (c_i.n_i)`` and the limits on ``N_i = c_i.n_i``.
It is a test extra only (``pip install .[test]``); the library needs numpy alone.

On 1 200 random grasps (400 each: generic, two parallel tangent planes, planes meeting at
infinity), with random loads, per-finger friction, safety factors and force limits:

- feasibility agrees, except within the boundary band: a disagreement is accepted only if
  the oracle itself flips between ``mu (1 - 1e-6)`` and ``mu (1 + 1e-6)``;
- the objective agrees to ``1e-6`` relative (``sum`` on all, ``max`` and ``equal`` on 300);
- our solutions satisfy equilibrium and the cones to ``1e-9`` relative;
- best efforts are minimal (the oracle is infeasible with every ``mu_i`` scaled by
  ``(1 - 1e-4)`` times our worst ratio, feasible with ``(1 + 1e-4)``), and ``required_mu``
  is the threshold (feasible ``1e-4`` above it, infeasible ``1e-4`` below; closer, Clarabel
  itself becomes unreliable).

"""

import math

from grasp_friction_node import Grasp
from grasp_friction_node.grip import min_normal_forces, ZERO_MU
from grasps import random_grasp
import numpy as np
import pytest

from test_grip import check_solution

cp = pytest.importorskip('cvxpy')
pytest.importorskip('clarabel')

N_CASES = 1200
N_OTHER = 300          # cases also solved with 'max' and 'equal'
BAND = 1e-6            # boundary band for feasibility disagreements (oracle's resolution)
MARGIN = 1e-4          # relative step in mu for the threshold checks (Clarabel stays robust)
LEX_WEIGHT = 1e-6      # weight of the total beside the largest force ('lex' oracle)
CLARABEL = {'solver': 'CLARABEL', 'tol_gap_abs': 1e-10, 'tol_gap_rel': 1e-10,
            'tol_feas': 1e-10, 'max_iter': 200}


def cross_matrix(p):
    return np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])


class Oracle:
    """The full formulation as a parametrised (DPP) CVXPY problem, canonicalised once."""

    def __init__(self, objective, upper, weight=None):
        self.load = cp.Parameter(6)
        self.px = [cp.Parameter((3, 3)) for _ in range(3)]
        self.n = [cp.Parameter(3) for _ in range(3)]
        self.kn = [cp.Parameter(3) for _ in range(3)]        # (mu_i / s) n_i
        self.tang = [cp.Parameter((3, 3)) for _ in range(3)]  # I - n_i n_i^T
        self.lo = cp.Parameter(3)
        self.hi = cp.Parameter(3) if upper else None
        c = [cp.Variable(3) for _ in range(3)]
        N = [self.n[i] @ c[i] for i in range(3)]
        cons = [self.load[:3] + c[0] + c[1] + c[2] == 0,
                self.load[3:] + sum(self.px[i] @ c[i] for i in range(3)) == 0]
        cons += [cp.norm(self.tang[i] @ c[i]) <= self.kn[i] @ c[i] for i in range(3)]
        cons += [N[i] >= self.lo[i] for i in range(3)]
        if upper:
            cons += [N[i] <= self.hi[i] for i in range(3)]
        if objective == 'sum':
            obj = N[0] + N[1] + N[2]
        elif objective == 'max':
            obj = cp.max(cp.hstack(N))
        elif objective == 'lex':
            # (max, sum) lexicographically, approximately: the least total's weight
            obj = cp.max(cp.hstack(N)) + (LEX_WEIGHT if weight is None else weight) * (
                N[0] + N[1] + N[2])
        else:
            cons += [N[0] == N[1], N[1] == N[2]]
            obj = N[0]
        self.N = N
        self.problem = cp.Problem(cp.Minimize(obj), cons)

    def _run(self, **kw):
        """Solve with Clarabel; return CVXPY's status, or 'error' where it raised."""
        try:
            self.problem.solve(**CLARABEL, **kw)
        except cp.error.SolverError:
            return 'error'
        return self.problem.status

    def solve(self, P, n, load, k, lo, hi):
        """``(status, objective value, N)``: status 'optimal' or 'infeasible'."""
        self.load.value = np.asarray(load, float)
        for i in range(3):
            self.px[i].value = cross_matrix(P[i])
            self.n[i].value = n[i]
            self.kn[i].value = k[i] * n[i]
            self.tang[i].value = np.eye(3) - np.outer(n[i], n[i])
        self.lo.value = np.asarray(lo, float)
        if self.hi is not None:
            self.hi.value = np.asarray(hi, float)
        st = self._run()
        if st in ('error', 'optimal_inaccurate', 'infeasible_inaccurate'):
            # CVXPY reuses the last Clarabel solver (update()), so such an answer depends
            # on the solves before it (a near-threshold case: 1.75e-6 below the least
            # total, where a fresh solver agrees with ours to 5e-12): a fresh solver, kept
            # where it decides
            first = (st, self.problem.value, [v.value for v in self.N])
            st = self._run(warm_start=False)
            if st not in ('optimal', 'infeasible'):
                st = first[0]
                if st == 'optimal_inaccurate':
                    return 'optimal', first[1], np.array(first[2])
        if st in ('optimal', 'optimal_inaccurate'):
            return 'optimal', self.problem.value, np.array([v.value for v in self.N])
        if st in ('infeasible', 'infeasible_inaccurate'):
            return 'infeasible', math.nan, None
        return 'error', math.nan, None


_ORACLES = {}


def oracle(objective, upper):
    key = (objective, bool(upper))
    if key not in _ORACLES:
        _ORACLES[key] = Oracle(objective, upper)
    return _ORACLES[key]


def oracle_solve(case, objective, mu=None, s=None):
    mu = case['mu'] if mu is None else mu
    s = case['s'] if s is None else s
    upper = np.isfinite(case['hi']).any()
    k = np.broadcast_to(mu, (3,)) / s
    return oracle(objective, upper).solve(case['P'], case['n'], case['load'], k,
                                          case['lo'], case['hi'])


def make_cases(seed=2024):
    rng = np.random.default_rng(seed)
    cases = []
    kinds = ('generic', 'parallel', 'infinity')
    for b in range(N_CASES):
        kind = kinds[b % 3]
        scale = rng.uniform(0.02, 0.2)
        P, n = random_grasp(rng, kind, scale=scale)
        g = Grasp(P, n)
        P, n = g.points, g.normals
        if rng.uniform() < 0.6:     # a load the contacts can resist, plus a disturbance
            load = -(rng.uniform(0.5, 2.0, size=3) @ g.nu)
            load = load + rng.normal(size=6) * np.r_[1, 1, 1, scale, scale, scale]
        else:                       # any load
            load = rng.normal(size=6) * np.r_[5, 5, 5, 5 * scale, 5 * scale, 5 * scale]
        F = np.linalg.norm(load[:3]) + np.linalg.norm(load[3:]) / scale
        mu = rng.uniform(0.3, 1.5) if rng.uniform() < 0.5 else rng.uniform(0.3, 1.5, 3)
        lo = np.zeros(3) if rng.uniform() < 0.6 else np.full(3, 0.05 * F)
        hi = np.full(3, np.inf) if rng.uniform() < 0.6 else np.full(3, 2.0 * F)
        s = 1.0 if b % 2 == 0 else 1.5
        cases.append({'kind': kind, 'P': P, 'n': n, 'load': load,
                      'mu': np.broadcast_to(mu, (3,)).copy(), 'lo': lo, 'hi': hi, 's': s})
    return cases


CASES = make_cases()


def ours(cases, objective):
    """Solve ``cases`` as batches (one per safety factor); results indexed like cases."""
    out = [None] * len(cases)
    for s in sorted({c['s'] for c in cases}):
        idx = [b for b, c in enumerate(cases) if c['s'] == s]
        sub = [cases[b] for b in idx]
        res = min_normal_forces(Grasp(np.stack([c['P'] for c in sub]),
                                      np.stack([c['n'] for c in sub])),
                                np.stack([c['load'] for c in sub]),
                                np.stack([c['mu'] for c in sub]), safety_factor=s,
                                min_force=np.stack([c['lo'] for c in sub]),
                                max_force=np.stack([c['hi'] for c in sub]),
                                objective=objective)
        for j, b in enumerate(idx):
            out[b] = {'status': str(res.status[j]), 'N': res.normal_forces[j],
                      'F': res.friction_wrenches[j], 'use': res.friction_use[j],
                      'required_mu': float(res.required_mu[j]),
                      'best_effort': bool(res.best_effort[j])}
    return out


class _One:
    """A single result in the layout ``check_solution`` expects."""

    def __init__(self, r):
        self.normal_forces, self.friction_wrenches = r['N'], r['F']


def on_boundary(case, objective):
    """Return whether the oracle flips between ``mu (1 - BAND)`` and ``mu (1 + BAND)``."""
    a = oracle_solve(case, objective, mu=case['mu'] * (1 - BAND))[0]
    b = oracle_solve(case, objective, mu=case['mu'] * (1 + BAND))[0]
    return a == 'infeasible' and b == 'optimal'


@pytest.fixture(scope='module')
def solved():
    """Our answers and the oracle's, for every objective."""
    out = {}
    for objective, cases in (('sum', CASES), ('max', CASES[:N_OTHER]),
                             ('equal', CASES[:N_OTHER])):
        mine = ours(cases, objective)
        ref = [oracle_solve(c, objective) for c in cases]
        out[objective] = (cases, mine, ref)
    return out


@pytest.mark.parametrize('objective', ['sum', 'max', 'equal'])
def test_feasibility_agrees(solved, objective):
    cases, mine, ref = solved[objective]
    assert all(r[0] != 'error' for r in ref), 'the oracle failed on a case'
    kinds = {c['kind'] for c, m in zip(cases, mine) if m['status'] == 'optimal'}
    assert kinds == {'generic', 'parallel', 'infinity'}
    n_feas = sum(m['status'] == 'optimal' for m in mine)
    least = 0.05 if objective == 'equal' else 0.2        # one actuator holds less
    assert least * len(cases) < n_feas < 0.95 * len(cases)   # both outcomes represented
    disagree = [b for b, (m, r) in enumerate(zip(mine, ref)) if m['status'] != r[0]]
    for b in disagree:
        assert on_boundary(cases[b], objective), (b, mine[b]['status'], ref[b][0])
    assert len(disagree) <= 0.01 * len(cases)


@pytest.mark.parametrize('objective', ['sum', 'max', 'equal'])
def test_objective_agrees(solved, objective):
    cases, mine, ref = solved[objective]
    f = {'sum': np.sum, 'max': np.max, 'equal': np.max}[objective]
    worst = 0.0
    compared = 0
    for c, m, r in zip(cases, mine, ref):
        if m['status'] == 'optimal' and r[0] == 'optimal':
            compared += 1
            err = abs(f(m['N']) - r[1]) / abs(r[1])
            worst = max(worst, err)
    assert compared >= 0.05 * len(cases)
    assert worst <= 1e-6, worst


@pytest.mark.parametrize('objective', ['sum', 'max', 'equal'])
def test_residuals(solved, objective):
    """Equilibrium, subspaces, cones and limits hold to 1e-9 relative at our answers."""
    cases, mine, _ = solved[objective]
    for c, m in zip(cases, mine):
        if m['status'] != 'optimal':
            continue
        check_solution(Grasp(c['P'], c['n']), c['load'], _One(m), c['mu'], c['s'],
                       c['lo'], c['hi'], tol=1e-9)
        if objective == 'equal':
            np.testing.assert_allclose(m['N'], m['N'][0], rtol=1e-12)


@pytest.mark.parametrize('objective', ['sum', 'equal'])
def test_best_effort_is_least_bad(solved, objective):
    """Infeasible: within the limits, and no forces have a smaller worst ratio."""
    cases, mine, ref = solved[objective]
    checked = 0
    for c, m in zip(cases, mine):
        if m['status'] != 'infeasible' or not np.isfinite(m['N']).all() or checked >= 80:
            continue
        assert m['best_effort']
        assert (m['N'] >= c['lo'] * (1 - 1e-12)).all()
        assert (m['N'] <= c['hi'] * (1 + 1e-12)).all()
        rho = m['use'].max()
        assert rho > 1.0 / c['s']
        if not 1e-6 < rho < 1e3:
            continue
        checked += 1
        st = oracle_solve(c, objective, mu=c['mu'] * rho * (1 - MARGIN), s=1.0)[0]
        assert st == 'infeasible', (rho, c['kind'])
        st = oracle_solve(c, objective, mu=c['mu'] * rho * (1 + MARGIN), s=1.0)[0]
        assert st == 'optimal', (rho, c['kind'])
    assert checked >= 20


@pytest.mark.parametrize('objective', ['sum', 'equal'])
def test_required_mu_is_threshold(solved, objective):
    """With a force limit: feasible just above ``required_mu``, infeasible just below."""
    cases, mine, _ = solved[objective]
    checked = 0
    for c, m in zip(cases, mine):
        mu_c = m['required_mu']
        if not np.isfinite(c['hi']).all() or not ZERO_MU < mu_c < 100 or checked >= 60:
            continue
        checked += 1
        assert probe(c, objective, mu_c, +1) == 'optimal'
        assert probe(c, objective, mu_c, -1) == 'infeasible'
    assert checked >= 20


def probe(case, objective, mu_c, side):
    """
    Return the oracle's status at ``mu_c (1 + side MARGIN)`` (common mu, no safety factor).

    Clarabel sometimes fails outright (a solver error, no status) that close to a
    threshold, depending on the last digits of its input; a failure is no evidence either
    way, so the probe is repeated ten times farther out.
    """
    for m in (MARGIN, 10 * MARGIN):
        st = oracle_solve(case, objective, mu=np.full(3, mu_c * (1 + side * m)), s=1.0)[0]
        if st != 'error':
            return st
    return st


@pytest.mark.parametrize('objective', ['sum', 'max'])
def test_required_mu_is_threshold_without_upper_limit(solved, objective):
    """
    Check ``required_mu`` as a threshold with no force limit.

    Also where it is approached only as the squeeze grows without bound: just below the
    threshold such a problem is nearly feasible at infinity, and Clarabel may fail to
    decide (status "inaccurate"); the margin then grows tenfold, up to 1e-2. Every such
    case is checked. The ratio iteration in ``N`` with a cap and a trust region (before
    2026-12-14) stopped short on 5 of the 1 200 cases, by up to a factor 14.
    """
    cases, mine, _ = solved[objective]
    checked = 0
    for c, m in zip(cases, mine):
        mu_c = m['required_mu']
        if np.isfinite(c['hi']).any() or not ZERO_MU < mu_c < 100:
            continue
        checked += 1
        for sign, want in ((1, 'optimal'), (-1, 'infeasible')):
            for margin in (MARGIN, 10 * MARGIN, 100 * MARGIN):
                st = oracle_solve(c, objective, mu=np.full(3, mu_c * (1 + sign * margin)),
                                  s=1.0)[0]
                if st != 'error':
                    break
            assert st == want, (mu_c, margin, c['kind'])
    assert checked >= 100 if objective == 'sum' else checked >= 20


def test_single_equals_batch_on_oracle_cases():
    """The one-grasp path (Python floats) gives the batch path's answers."""
    mine = ours(CASES[:90], 'sum')
    for c, m in zip(CASES[:90], mine):
        r = min_normal_forces(Grasp(c['P'], c['n']), c['load'], c['mu'], safety_factor=c['s'],
                              min_force=c['lo'], max_force=c['hi'])
        assert r.status == m['status']
        if r.status == 'optimal':
            scale = max(1.0, np.abs(r.normal_forces).max())
            np.testing.assert_allclose(r.normal_forces, m['N'], atol=1e-8 * scale)
        np.testing.assert_allclose(r.required_mu, m['required_mu'], rtol=1e-5, atol=ZERO_MU)


@pytest.mark.parametrize('objective', ['sum', 'max'])
def test_single_best_effort_is_least_bad(objective):
    """The one-grasp path's best efforts (Newton on the ratio's KKT system) are least bad."""
    checked = 0
    for c in CASES:
        r = min_normal_forces(Grasp(c['P'], c['n']), c['load'], c['mu'], safety_factor=c['s'],
                              min_force=c['lo'], max_force=c['hi'], objective=objective)
        if r.status != 'infeasible' or not np.isfinite(r.normal_forces).all():
            continue
        rho = r.friction_use.max()
        if not 1e-6 < rho < 1e3:
            continue
        checked += 1
        assert oracle_solve(c, objective, mu=c['mu'] * rho * (1 - MARGIN), s=1.0)[0] \
            == 'infeasible'
        assert oracle_solve(c, objective, mu=c['mu'] * rho * (1 + MARGIN), s=1.0)[0] \
            == 'optimal'
        if checked == 40:
            break
    assert checked == 40


# Thin cones (mu / s ~ 0.003-0.005, the accuracy audit of 2026-12-15, cases H and I): the
# one-grasp solvers lost the feasible set or the least-bad point there; an infeasible
# answer is now checked on the cones with their friction rows divided by mu / s.
THIN_HELD = {   # mu 1e-6 above the threshold: was 'infeasible' with a worst ratio of 42.6
    'P': np.array([[0.0077436324529676585, -0.004330677480416543, 0.028096411674418433],
                   [0.012849557060123633, 0.015601183069116759, -0.015083121759943164],
                   [-0.02339254365981715, -0.03144865959349162, 3.629795881708217e-05]]),
    'n': np.array([[0.6513502157537339, 0.315790102071303, -0.6899416699050437],
                   [0.2702297938952822, 0.6298787492671826, -0.7281679886625908],
                   [0.4912863065980456, 0.4749340422087691, -0.7301201411415045]]),
    'load': np.array([-2.345534512442328, -2.0495391820500823, 3.2869781749834304,
                      -0.023201683877299085, -0.02406834320980929, -0.021526837325466466]),
    'mu': 0.0032241835125912544, 's': 1.0, 'lo': np.zeros(3), 'hi': np.full(3, np.inf)}
THIN_DROPPED = {   # infeasible: the best effort's worst ratio was 200.5 (least: 2.158)
    # (normals of any length, as the audit drew them; the oracle takes unit ones)
    'P': np.array([[-0.002251373335403402, 0.025095571363774258, -0.003689923379473885],
                   [-0.0013747811219425414, -0.0074365781567642935, -0.005823623315928644],
                   [-0.019525836432332546, 0.012800880530572562, -0.0010508081960259737]]),
    'n': np.array([[-0.30124258550663485, -1.306613129792642, -2.3105074209225758],
                   [0.1358961908841029, 0.5894377350378476, 1.0423133136530427],
                   [-1.4714924228801265, -0.22064907363613126, 0.10427059912857567]]),
    'load': np.array([1.240592670173998, 0.19366529433094662, -0.18015134873213845,
                      0.0460728137075931, -0.0017421223738028628, -0.027538734413327087]),
    'mu': 0.007716509899141919, 's': 1.6966291247770675, 'lo': np.zeros(3),
    'hi': np.full(3, np.inf)}


for _case in (THIN_HELD, THIN_DROPPED):
    _case['n'] = _case['n'] / np.linalg.norm(_case['n'], axis=1, keepdims=True)


def _thin(case):
    g = Grasp(case['P'], case['n'])
    return g, min_normal_forces(g, case['load'], case['mu'], safety_factor=case['s'])


def test_thin_cones_held_load_is_optimal():
    g, r = _thin(THIN_HELD)
    assert r.status == 'optimal' and not r.best_effort
    st, value, _ = oracle_solve(THIN_HELD, 'sum')
    assert st == 'optimal'
    assert r.normal_forces.sum() == pytest.approx(value, rel=1e-6)
    check_solution(g, THIN_HELD['load'], r, THIN_HELD['mu'])
    # the wrenches are those of the forces (the rows were divided: scaled back)
    np.testing.assert_allclose(r.friction_wrenches,
                               g.friction_wrenches(THIN_HELD['load'], r.normal_forces),
                               atol=1e-12 * r.normal_forces.max())
    assert probe(THIN_HELD, 'sum', r.required_mu, +1) == 'optimal'
    assert probe(THIN_HELD, 'sum', r.required_mu, -1) == 'infeasible'


def test_thin_cones_best_effort_is_least_bad():
    g, r = _thin(THIN_DROPPED)
    assert r.status == 'infeasible' and r.best_effort
    rho = r.friction_use.max()
    assert rho < 2.2
    c = THIN_DROPPED
    assert probe(c, 'sum', c['mu'] * rho, -1) == 'infeasible'
    assert probe(c, 'sum', c['mu'] * rho, +1) == 'optimal'
    assert r.required_mu == pytest.approx(c['mu'] * rho, rel=1e-9)
    np.testing.assert_allclose(r.friction_wrenches,
                               g.friction_wrenches(c['load'], r.normal_forces),
                               atol=1e-12 * r.normal_forces.max())
    # the next call from its token gives the same answer (the token starts it cold)
    r2 = min_normal_forces(g, c['load'], c['mu'], safety_factor=c['s'],
                           warm_start=r.warm_start)
    np.testing.assert_allclose(r2.normal_forces, r.normal_forces, rtol=1e-9)


def make_thin_cases(n=60, seed=77):
    """
    Cases as :func:`make_cases` with a small ``mu / s`` (below 0.1) for one finger or all.

    Every third case has per-finger ``mu``: one finger's slope below 0.1, the others' up to
    15 times it (some above 0.1).
    """
    cases = make_cases(seed)[:n]
    rng = np.random.default_rng(seed)
    for b, c in enumerate(cases):
        k = 10 ** rng.uniform(-2.7, -1.05)
        c['mu'] = c['s'] * k * (np.r_[1.0, rng.uniform(1, 15, 2)] if b % 3 == 2 else np.ones(3))
        if b % 2:       # a squeeze plus a disturbance that friction of that slope can hold
            nu = Grasp(c['P'], c['n']).nu
            scale = np.linalg.norm(c['P'], axis=1).max()
            c['load'] = -(rng.uniform(0.5, 2.0, size=3) @ nu) + k * rng.normal(
                size=6) * np.r_[1, 1, 1, scale, scale, scale]
    return cases


THIN = make_thin_cases()


def probe_scaled(case, objective, rho, side):
    """Return the oracle's status with every ``mu_i`` times ``rho (1 + side MARGIN)``."""
    for m in (MARGIN, 10 * MARGIN):
        st = oracle_solve(case, objective, mu=case['mu'] * rho * (1 + side * m), s=1.0)[0]
        if st != 'error':
            return st
    return st


def _mu_arg(c):
    """Return a common ``mu`` as a number (as most callers pass it), else the array."""
    return float(c['mu'][0]) if (c['mu'] == c['mu'][0]).all() else c['mu']


@pytest.mark.parametrize('objective, n', [('sum', 60), ('max', 21), ('equal', 21)])
def test_thin_cones_agree_with_the_oracle(objective, n):
    """One grasp, ``mu_i / s`` 0.002-0.09 somewhere: feasibility, objective, best efforts."""
    statuses, least_bad = set(), 0
    for c in THIN[:n]:
        g = Grasp(c['P'], c['n'])
        r = min_normal_forces(g, c['load'], _mu_arg(c), safety_factor=c['s'],
                              min_force=c['lo'], max_force=c['hi'], objective=objective)
        statuses.add(r.status)
        st, value, _ = oracle_solve(c, objective)
        assert st != 'error'
        if st != r.status:
            assert on_boundary(c, objective), (r.status, st)
            continue
        N = r.normal_forces
        if not np.isfinite(N).all():
            continue
        np.testing.assert_allclose(r.friction_wrenches, g.friction_wrenches(c['load'], N),
                                   rtol=0, atol=1e-12 * max(np.abs(N).max(), 1.0))
        if r.status == 'optimal':
            check_solution(g, c['load'], r, c['mu'], c['s'], c['lo'], c['hi'])
            total = N.sum() if objective == 'sum' else N.max()
            assert total == pytest.approx(value, rel=1e-6)
            continue
        rho = r.friction_use.max()
        if 1e-6 < rho < 1e3:
            below = probe_scaled(c, objective, rho, -1)
            above = probe_scaled(c, objective, rho, +1)
            if 'error' in (below, above):
                continue        # the oracle failed at both margins: no evidence either way
            least_bad += 1
            assert (below, above) == ('infeasible', 'optimal')
    # (an equal squeeze rarely holds these loads: 'equal' checks the best efforts)
    assert statuses == ({'infeasible'} if objective == 'equal' else {'optimal', 'infeasible'})
    assert least_bad >= n // 4


@pytest.mark.parametrize('objective', ['sum', 'max', 'equal'])
def test_thin_cones_batch_agrees_with_one_grasp(objective):
    """A batch takes thin cones as one grasp does: status, objective, worst ratio, required_mu."""
    for s in (1.0, 1.5):
        sub = [c for c in THIN if c['s'] == s]
        rb = min_normal_forces(
            Grasp(np.stack([c['P'] for c in sub]), np.stack([c['n'] for c in sub])),
            np.stack([c['load'] for c in sub]), np.stack([c['mu'] for c in sub]),
            safety_factor=s, min_force=np.stack([c['lo'] for c in sub]),
            max_force=np.stack([c['hi'] for c in sub]), objective=objective)
        for j, c in enumerate(sub):
            r = min_normal_forces(Grasp(c['P'], c['n']), c['load'], _mu_arg(c),
                                  safety_factor=s, min_force=c['lo'], max_force=c['hi'],
                                  objective=objective)
            assert r.status == rb.status[j]
            assert r.required_mu == pytest.approx(rb.required_mu[j], rel=1e-7, abs=1e-12)
            N, Nb = r.normal_forces, rb.normal_forces[j]
            if not np.isfinite(N).all():
                assert not np.isfinite(Nb).all()
            elif r.status == 'infeasible':
                # (the least total among the least-bad points, a tie-break, to ~1e-5)
                assert r.friction_use.max() == pytest.approx(rb.friction_use[j].max(),
                                                             rel=1e-7)
            elif objective == 'max':
                assert N.max() == pytest.approx(Nb.max(), rel=1e-8)
            else:
                np.testing.assert_allclose(N, Nb, rtol=1e-8, atol=1e-8 * N.max())


@pytest.mark.parametrize('objective', ['sum', 'max'])
def test_thin_cones_best_effort_does_not_depend_on_mu(objective):
    """
    With one common ``mu``, the least-bad forces minimise ``max_i |F_i| / N_i``.

    ``mu`` only scales that ratio, so from ``mu = 1e-3`` down to the least accepted
    ``1e-6`` (THIN_HELD needs 0.00322) the best effort is one point, its worst friction
    use ``required_mu / mu``; batch and one grasp alike. (Divided rows with a floored
    divisor had lost it below 1e-12: NaN forces, ``required_mu`` 34 for 0.0032.) And
    ``mu / s`` exactly at the least accepted passes.
    """
    c = THIN_HELD
    g = Grasp(c['P'], c['n'])
    gb = Grasp(c['P'][None], c['n'][None])
    ref = None
    for mu, s in ((1e-3, 1.0), (1e-4, 1.0), (1e-5, 1.0), (1e-6, 1.0), (1.5e-6, 1.5)):
        for lo, hi in ((0.0, math.inf), (0.1, 100.0)):
            r = min_normal_forces(g, c['load'], mu, safety_factor=s, min_force=lo,
                                  max_force=hi, objective=objective)
            rb = min_normal_forces(gb, c['load'], mu, safety_factor=s, min_force=lo,
                                   max_force=hi, objective=objective)
            assert r.status == rb.status[0] == 'infeasible'
            ref = r.normal_forces if ref is None else ref
            for N, use, req in ((r.normal_forces, r.friction_use, r.required_mu),
                                (rb.normal_forces[0], rb.friction_use[0], rb.required_mu[0])):
                np.testing.assert_allclose(N, ref, rtol=1e-7)
                assert use.max() * mu == pytest.approx(req, rel=1e-7)
                assert req == pytest.approx(0.0032241803, rel=1e-8)


def test_thin_cones_required_mu_below_its_resolution_is_zero():
    """A ``required_mu`` under ``ZERO_MU`` reads 0 at any ``mu`` (a review's case: 4.9e-6)."""
    P = np.array([[0.00635707945290372, 0.01118597838217256, -0.00961391098381854],
                  [0.02065005775604702, 0.0252537240844526, 0.02481130339441986],
                  [0.00726762075150119, -0.00627567759237126, 0.03256197187394828]])
    n = np.array([[0.5384845311219671, -0.4698098800943628, 0.699509175285125],
                  [-0.36545428297341465, -0.9258523180247896, 0.09612831146187614],
                  [0.2625359254278205, 0.7501780060731472, -0.6068837179096792]])
    load = np.array([-0.8168290756863703, 0.6199108352222578, -0.3229328825113805,
                     -0.00228460423817502, 0.00796389088506274, 0.01400720416758763])
    for mu in (0.01, 0.099, 1.0):
        r = min_normal_forces(Grasp(P, n), load, mu, min_force=0.18691890950871748)
        rb = min_normal_forces(Grasp(P[None], n[None]), load, mu,
                               min_force=0.18691890950871748)
        assert r.required_mu == rb.required_mu[0] == 0.0


def test_thin_cones_max_second_stage_is_least():
    """A thin ``'max'``: the least total among the least-largest commands (a review)."""
    c = {'P': np.array([[0.035, 0, 0.01], [-0.03, 0.018, -0.005], [-0.028, -0.02, 0.004]]),
         'n': np.array([[-0.9938079899999066, 0.04969039949999533, -0.09938079899999064],
                        [0.8608284620211166, -0.5063696835418333, 0.05063696835418352],
                        [0.8, 0.6, 0]]),
         'load': np.array([-3.7982822001134902, 0.09041413861449242, 0.19394757159235021,
                           0.022987494772058619, 0.034655000763398496,
                           -0.0032668712613541013]),
         'mu': np.full(3, 0.003), 's': 1.5, 'lo': np.full(3, 0.5), 'hi': np.full(3, 100.0)}
    r = min_normal_forces(Grasp(c['P'], c['n']), c['load'], 0.003, safety_factor=1.5,
                          min_force=0.5, max_force=100.0, objective='max')
    st, t, _ = oracle_solve(c, 'max')
    assert st == r.status == 'optimal'
    assert r.normal_forces.max() == pytest.approx(t, rel=1e-7)
    st, least, _ = oracle_solve(dict(c, hi=np.full(3, t * (1 + 1e-9))), 'sum')
    assert st == 'optimal'
    # (the divided problem at its own scale had stopped 0.27 % above: 15.3275 for 15.2860)
    assert r.normal_forces.sum() <= least * (1 + 1e-5)


def test_max_is_the_lexicographic_least_total():
    """
    ``'max'``: the least total among the least-largest commands, against a weighted oracle.

    Clarabel minimises ``max N + 1e-6 sum N`` on the full formulation: where the least
    largest force is reached at one point (a strict minimum of the first stage, most
    cases), its answer is that point to ``O(1e-6)``. Since session 13 ours is that point
    itself; before, a second stage on a set without interior (``sum`` with ``N <= t``)
    relaxed ``t`` by up to 1e-8, which moves the other forces like its square root: on
    these 300 cases 92 of 144 held answers were within 1e-6 of the oracle's (the worst
    9.5e-5 off), now 123 (the worst 3.9e-5). Where one finger alone sets the largest
    force, the least-largest commands form a set and the second stage still runs: there
    the batch's answer is 2.1e-4 off on one case, before as now (docs/grip.md, "Known
    issues"). Single grasps and the batch alike.
    """
    cases = CASES[:N_OTHER]
    mine = ours(cases, 'max')
    errs = {'single': [], 'batch': []}
    for c, m in zip(cases, mine):
        st, _, ref = oracle_solve(c, 'lex')
        one = min_normal_forces(Grasp(c['P'], c['n']), c['load'], c['mu'],
                                safety_factor=c['s'], min_force=c['lo'], max_force=c['hi'],
                                objective='max')
        if st != 'optimal' or one.status != 'optimal':
            continue
        assert m['status'] == 'optimal'
        for key, N in (('single', one.normal_forces), ('batch', m['N'])):
            errs[key].append(np.abs(N - ref).max() / ref.max())
    for key, e in errs.items():
        e = np.array(e)
        assert len(e) >= 100
        assert (e <= 1e-6).mean() >= 0.8, (key, (e <= 1e-6).mean())
        assert e.max() <= 5e-4, (key, e.max())


def test_max_where_one_cone_alone_sets_the_largest_force():
    """
    ``'max'`` where finger ``j``'s cone alone sets the largest force: exact, both stages.

    The other fingers' normal forces make friction at ``j`` along one direction only, so
    its cone alone needs ``N_j >= t`` (closed form); where a command reaches ``t``, the
    least-largest commands are a segment, and the least total is an end of it
    (``_walk.least_largest_alone``, since session 13). The interior point had left that
    first stage uncertified (two active rows), and the second stage on a set without
    interior relaxed ``t`` by up to 1e-8 (largest forces up to 1e-8 above Clarabel's, the
    others up to 5.6e-4 from the lexicographic point on the bench generator's 28 cases).
    Checked: the largest force is Clarabel's to 1e-9, and Clarabel on
    ``max N + w sum N`` converges to our forces as ``w`` falls (error about ``w``: a
    tenth of it at ``w / 10``, until Clarabel's own 1e-10 on ``max N`` swamps ``w sum N``,
    below ``w = 1e-6``).
    """
    from grasp_friction_node import _walk, grip
    rng = np.random.default_rng(17)
    lex = {w: Oracle('lex', False, weight=w) for w in (1e-4, 1e-5, 1e-6)}
    cases = 0
    for _ in range(600):
        P, n = random_grasp(rng, 'generic', scale=rng.uniform(0.02, 0.2))
        g = Grasp(P, n)
        load = -(rng.uniform(0.5, 2.0, size=3) @ g.nu) + 0.3 * rng.normal(size=6) * np.r_[
            1, 1, 1, 0.05, 0.05, 0.05]
        A, Gf = g._tangent_affine()[:2]
        gf = grip._load_friction(A, load.tolist())
        F0 = max(math.hypot(gf[2 * i], gf[2 * i + 1]) for i in range(3))
        gs = [v / F0 for v in gf]
        if all(_walk.least_largest_alone(gs, Gf, [1.2] * 3, [0.0] * 3, [math.inf] * 3, j)
               is None for j in range(3)):
            continue
        cases += 1
        c = {'P': g.points, 'n': g.normals, 'load': load, 'mu': np.full(3, 1.2), 's': 1.0,
             'lo': np.zeros(3), 'hi': np.full(3, np.inf)}
        r = min_normal_forces(g, load, 1.2, objective='max')
        assert r.status == 'optimal'
        check_solution(g, load, r, 1.2, tol=1e-12)
        st, t, _ = oracle_solve(c, 'max')
        assert st == 'optimal'
        assert r.normal_forces.max() == pytest.approx(t, rel=1e-9)
        err = {}
        for w, o in lex.items():
            st, _, ref = o.solve(c['P'], c['n'], load, c['mu'], c['lo'], c['hi'])
            err[w] = np.abs(r.normal_forces - ref).max() / ref.max()
        assert min(err.values()) <= 1e-4, err
        if err[1e-4] > 1e-5:
            assert err[1e-5] <= 0.3 * err[1e-4], err
        if cases == 12:
            break
    assert cases >= 8


def _least_total_oracle(grasp, load, mu, rho, lo, hi):
    """Clarabel: the least total with every ratio within ``rho (1 + 1e-9)`` (reduced form)."""
    import cvxpy as cp
    g, G = grasp.friction_affine(load)
    mu = np.broadcast_to(mu, (3,))
    N = cp.Variable(3)
    cons = [cp.norm(g[i] + G[i] @ N) <= rho * (1 + 1e-9) * mu[i] * N[i] for i in range(3)]
    cp.Problem(cp.Minimize(cp.sum(N)), cons + [N >= lo, N <= hi]).solve(solver=cp.CLARABEL)
    return N.value


@pytest.mark.parametrize('mu, s, lo, hi', [(0.5, 1.0, 1.0, 100.0), (0.5, 1.0, 5.0, 100.0),
                                           ((0.3, 0.5, 0.8), 1.5, 1.0, 3.0)])
def test_best_efforts_on_the_demo_motion_are_the_least_total(mu, s, lo, hi):
    """
    Best efforts on the demo's motion are the least total among the least-bad commands.

    A review's find: with a `min_force` or a tight `max_force`, the least-total stage of a
    best effort failed (the widened set too thin for the interior point at 1e-11: the
    iteration's point kept, up to 16 % above the least total; in a batch, the batched
    interior point stopped at points up to 36 % above it), warm and cold and batch
    differing. Cold, warm and batch now agree with Clarabel's least total.
    """
    from grasp_friction_node.scenario import generate
    sc = generate(duration=4.0, rate=100.0, contacts_rate=25.0, seed=7, tilt_deg=50,
                  shake_accel=8)
    g = Grasp(sc.points, sc.normals)
    idx = np.arange(150, 280)
    kw = {'safety_factor': s, 'min_force': lo, 'max_force': hi}
    T = len(idx)
    gb = Grasp(np.broadcast_to(sc.points, (T, 3, 3)), np.broadcast_to(sc.normals, (T, 3, 3)))
    rb = min_normal_forces(gb, sc.wrenches[idx], np.broadcast_to(mu, (3,)), **kw)
    prev, checked = None, 0
    for b, t in enumerate(idx):
        cold = min_normal_forces(g, sc.wrenches[t], mu, **kw)
        warm = min_normal_forces(g, sc.wrenches[t], mu, warm_start=prev, **kw)
        prev = warm.warm_start
        warm.required_mu                    # (reading it must not change later answers)
        assert cold.status == warm.status == rb.status[b]
        if cold.status != 'infeasible':
            continue
        tot = [cold.normal_forces.sum(), warm.normal_forces.sum(), rb.normal_forces[b].sum()]
        np.testing.assert_allclose(tot[1:], tot[0], rtol=1e-4)  # (~ sqrt of the slack)
        if checked < 8 or b % 4 == 0:
            k = np.broadcast_to(mu, (3,)) / s
            use = cold.friction_use * np.broadcast_to(mu, (3,)) / k      # |F| / (k N)
            ref = _least_total_oracle(g, sc.wrenches[t], k, use.max(), lo, hi)
            assert tot[0] <= ref.sum() * (1 + 1e-4), (t, tot[0], ref.sum())
            checked += 1
    assert checked >= 5


# Near the feasibility threshold with no upper force limit the least forces are tens to
# thousands of times the load's friction scale, a finger near its apex or at its lower
# limit; the primal-dual solvers lose their way there (docs/grip.md, "Known issues", E,
# F, G) and a primal barrier from the ratio's point inside every cone takes over.
def _friction_scale(g, load, lo):
    """Return the largest friction at ``N = 0`` or lower limit [N] (the solvers' scale)."""
    return max(np.linalg.norm(g.friction_wrenches(load, np.zeros(3))[:, :3], axis=1).max(),
               np.max(lo))


def test_near_threshold_loads_are_held_with_the_least_total():
    """
    Just above our own ``required_mu``, a load is held, with Clarabel's least total.

    On the oracle cases without an upper limit, at ``mu = required_mu (1 + d)`` for
    ``d`` = 1e-4, 1e-3, 1e-2: before session 12, 112 of 2 193 such solves came back
    infeasible although the oracle (and our own ``required_mu``) holds them, and two
    'optimal' totals were 6 % and 24 % above the least (the ratio's point inside every
    cone, returned as it was). Now 4 of them stay infeasible, each needing a total
    4e5-2e6 times the load's friction scale (beyond the solvers' limit of a finite
    squeeze, 1e5), and every changed answer is within 5.2e-7 of Clarabel's; this test
    runs the first 480 cases.
    """
    checked = far = 0
    for c in CASES[:480]:
        if np.isfinite(c['hi']).any():
            continue
        g = Grasp(c['P'], c['n'])
        rm = float(min_normal_forces(g, c['load'], 1.0, min_force=c['lo']).required_mu)
        if not 1e-3 < rm < 50:
            continue
        for d in (1e-4, 1e-3, 1e-2):
            mu = rm * (1 + d)
            r = min_normal_forces(g, c['load'], mu, min_force=c['lo'])
            st, val, _ = oracle_solve(c, 'sum', mu=np.full(3, mu), s=1.0)
            if st != 'optimal':
                continue
            checked += 1
            if r.status == 'infeasible':
                assert val > 1e5 * _friction_scale(g, c['load'], c['lo']), (c['kind'], d)
                far += 1
                continue
            assert r.status == 'optimal'
            check_solution(g, c['load'], r, mu, 1.0, c['lo'], math.inf, tol=1e-9)
            assert r.normal_forces.sum() == pytest.approx(val, rel=1e-6), (c['kind'], d)
            # held at mu: what it needs is no more than mu
            assert r.required_mu <= mu * (1 + 1e-12)
    assert checked >= 400 and far <= checked // 100


def test_near_threshold_max_is_held_with_the_least_largest_force():
    """
    ``'max'`` just above its ``required_mu``: held, its largest force Clarabel's or less.

    As for ``'sum'`` (the barrier of ``min t`` with ``N_i <= t``, then the least total
    below it): on the first 600 oracle cases without an upper limit (1 050 solves), 25
    had been reported infeasible that Clarabel holds and one largest force was 14 times
    Clarabel's; now 2 are infeasible (one needs 4e5 times the load's scale). Clarabel is
    inaccurate here at times (on one case its two runs differ by 2.7e-6, both above our
    answer, whose cones hold): so ours may be below it, never above by more than 1e-6.
    This test runs the first 240 cases.
    """
    checked = off = 0
    for c in CASES[:240]:
        if np.isfinite(c['hi']).any():
            continue
        g = Grasp(c['P'], c['n'])
        rm = float(min_normal_forces(g, c['load'], 1.0, min_force=c['lo'],
                                     objective='max').required_mu)
        if not 1e-3 < rm < 50:
            continue
        for d in (1e-4, 1e-3, 1e-2):
            mu = rm * (1 + d)
            r = min_normal_forces(g, c['load'], mu, min_force=c['lo'], objective='max')
            st, val, _ = oracle_solve(c, 'max', mu=np.full(3, mu), s=1.0)
            if st != 'optimal':
                continue
            checked += 1
            if r.status != 'optimal':
                off += 1
                continue
            check_solution(g, c['load'], r, mu, 1.0, c['lo'], math.inf, tol=1e-9)
            assert r.normal_forces.max() <= val * (1 + 1e-6), (c['kind'], d)
    assert checked >= 200 and off <= checked // 100


def _kkt_multipliers(g, load, N, mu, lo, tol=1e-6):
    """
    Lagrange multipliers of ``min sum N`` at ``N`` from the public API alone.

    The friction ``F_i(N)`` is affine in ``N`` (eq. 2), so its derivatives are exact
    differences of :meth:`Grasp.friction_wrenches`. The active constraints (cones tight
    to ``tol`` relative, lower limits) must balance the objective's gradient:
    ``1 + sum_k lam_k grad c_k = 0``; returns the multipliers and the residual.
    """
    F0 = g.friction_wrenches(load, N)[:, :3]
    D = [g.friction_wrenches(load, N + e)[:, :3] - F0 for e in np.eye(3)]   # dF_i/dN_j
    rows = []
    for i in range(3):
        r = np.linalg.norm(F0[i])
        if r >= mu * N[i] * (1 - tol):
            grad = np.array([D[j][i] @ F0[i] / r for j in range(3)])
            grad[i] -= mu
            rows.append(grad)                            # |F_i| - mu N_i <= 0
        if lo[i] > 0 and N[i] <= lo[i] * (1 + tol):
            rows.append(-np.eye(3)[i])                   # lo_i - N_i <= 0
    A = np.array(rows).T
    lam, *_ = np.linalg.lstsq(A, -np.ones(3), rcond=None)
    return lam, np.abs(np.ones(3) + A @ lam).max()


# the audit's case G (docs/known_issues/audit_2026-12-15.json)
CASE_G_P = np.array([[-0.21789547984044774, -0.20479783320452621, 0.11791303086325243],
                     [0.22046798665385084, 0.1675365098310243, -0.18689745035494093],
                     [0.5573440603850308, 0.009059325150400806, 0.05686741308128584]])
CASE_G_N = np.array([[0.10913229590037922, 1.6373155649136033, -0.8803118385487672],
                     [-0.16852539141636336, -2.5283922066575917, 1.359404161123068],
                     [0.4578096920411938, -2.210223664215875, -1.1640382815000734]])
CASE_G_MU, CASE_G_LO = 0.8452093905905841, np.full(3, 2.203858152399593)


def test_feasible_point_that_is_not_least_is_not_returned():
    """
    The audit's case G: held at 53 493.1256 N, returned 'optimal' at 60 592.9 N before.

    ``mu`` 1e-4 above the threshold with a lower limit, forces ~24 000 times its friction
    scale: the main solve failed, and the ratio's point (every cone slack) was returned as
    the answer, 13 % above the least. Clarabel itself is inaccurate there (its point breaks
    finger 3's cone by 1.7e-5 relative and its lower limit by 4.7e-6 N), so the answer is
    checked by its KKT conditions, computed from the public API alone: fingers 2 and 3
    on their cones, finger 3 at its lower limit, non-negative multipliers. Its
    ``required_mu`` had come out above ``mu`` (0.845300 > 0.845209).
    """
    P, n = CASE_G_P, CASE_G_N
    load = np.array([-0.3459509966862919, 0.8953614103364518, 1.095450284481608,
                     -0.03417965894638325, -0.3091568705780267, 1.1001496398725055])
    mu, lo = CASE_G_MU, CASE_G_LO
    g = Grasp(P, n)
    r = min_normal_forces(g, load, mu, min_force=lo)
    assert r.status == 'optimal'
    check_solution(g, load, r, mu, 1.0, lo, math.inf, tol=1e-9)
    N = r.normal_forces
    assert N.sum() == pytest.approx(53493.1256, rel=1e-8)
    lam, resid = _kkt_multipliers(g, load, N, mu, lo)
    assert len(lam) == 3 and (lam >= 0).all() and resid < 1e-9
    assert r.required_mu <= mu


def test_holdable_load_whose_ratio_stops_short_is_held():
    """
    Case G's load drifted by 1e-5 of its force: the ratio stopped short of its minimum.

    The min-max ratio, uncertified, stopped at a worst ratio of 1.00014 (its interior
    point loses its way there as the main one does): reported infeasible, with a
    ``required_mu`` of 0.845328 above ``mu``, while a warm start from G's answer found
    and certified forces that hold it. A phase one by the barrier (``min tau`` with the
    cones widened by ``tau``) now finds forces with every cone slack, and the barrier goes
    on from there; the answer is checked by its KKT conditions as G's.
    """
    P, n = CASE_G_P, CASE_G_N
    load = np.array([-0.3459491654371792, 0.8953594862412614, 1.0954596121786424,
                     -0.03417813108581962, -0.3091646725532066, 1.1001549064712415])
    mu, lo = CASE_G_MU, CASE_G_LO
    g = Grasp(P, n)
    r = min_normal_forces(g, load, mu, min_force=lo)
    assert r.status == 'optimal'
    check_solution(g, load, r, mu, 1.0, lo, math.inf, tol=1e-9)
    lam, resid = _kkt_multipliers(g, load, r.normal_forces, mu, lo)
    assert (lam >= 0).all() and resid < 1e-9
    assert r.required_mu <= mu
    # a batch sends such a member one by one (it had come back infeasible, its own
    # required_mu below mu)
    rb = min_normal_forces(Grasp(P[None], n[None]), load[None], mu, min_force=lo)
    assert rb.status[0] == 'optimal'
    np.testing.assert_allclose(rb.normal_forces[0], r.normal_forces, rtol=1e-9)


def test_feasible_only_far_out_without_a_finite_ratio_minimiser():
    """
    The audit's case F: Clarabel holds it with 1 925.127 N; it was reported infeasible.

    The ratio's infimum (0.952) lies at an unbounded squeeze, and both interior points and
    the batch of one stop (a finger near its apex, 22.5 N beside 1 015 and 888 N). With the
    forces capped at 1e3 times the friction scale the ratio has a point inside every cone,
    and the barrier goes from there, polished by Newton on its active set (its
    stationarity holds to 2e-9 from terms of 2 000). One grasp and a batch agree.
    """
    P = np.array([[0.11662768814729271, 0.14367620176145984, 0.021758337342090376],
                  [0.4112824718663588, -0.1382549290840321, -0.07305754807465906],
                  [0.22631465639844026, -0.0022281578115965774, -0.01451760936541665]])
    n = np.array([[0.24616370165593954, -0.4054703862406674, 0.19280384165040296],
                  [-0.36131853589682345, -0.1620447755275515, 0.03390895031143568],
                  [-2.3121641431032547, 0.4342198229880058, 0.8907020871628952]])
    load = np.array([-9.982447752131906, 2.2055724984024407, -6.439297800783493,
                     0.8932906406032762, 0.29457042366174413, 0.5021701845420917])
    mu = 0.9371174207118046
    g = Grasp(P, n)
    r = min_normal_forces(g, load, mu)
    rb = min_normal_forces(Grasp(P[None], n[None]), load[None], mu)
    case = {'P': g.points, 'n': g.normals, 'load': load, 'mu': np.full(3, mu), 's': 1.0,
            'lo': np.zeros(3), 'hi': np.full(3, np.inf)}
    st, val, _ = oracle_solve(case, 'sum')
    assert st == 'optimal' and val == pytest.approx(1925.127, rel=1e-6)
    assert r.status == rb.status[0] == 'optimal'
    check_solution(g, load, r, mu, tol=1e-9)
    assert r.normal_forces.sum() == pytest.approx(val, rel=1e-8)
    np.testing.assert_allclose(rb.normal_forces[0], r.normal_forces, rtol=1e-6)
    assert r.required_mu < mu
