"""
Dedicated solvers for the grip-force problem: three variables, three 3-D cones.

The grip problem of :mod:`grasp_friction_node.grip`, scaled so that forces are of order
one, is a second-order cone program (SOCP) in the normal forces ``N`` (3 numbers)

    minimise  c . x    subject to  ||g_i + G_i N|| <= k_i N_i  (i = 1, 2, 3),  rows on x,

with ``x = N`` (objective ``sum``) or ``x = (N, t)`` (objective ``max``). Three solvers
share this module, all numpy-only and all written once for two kinds of *components*:
a component is a Python ``float`` (one grasp: numpy's ~1 µs per call would dominate a
problem this small) or a 1-D array ``(B,)`` (a batch, one member per element). The code
is straight-line arithmetic on components; the few branches go through :class:`_Ops`.

1. :func:`ipm`: a primal-dual interior-point method for any SOCP with ``n <= 4``
   variables, three 3-D second-order cones and a few linear rows (Nesterov-Todd scaling,
   Mehrotra predictor-corrector, infeasible start). Robust, ~10 iterations; the cold
   solver. (A batch runs it on stacked arrays, :mod:`._ipm_batch`: each component a
   numpy call cost ~1 500 calls per iteration.)
2. :func:`newton`: Newton's method on the KKT system of a guessed *active set*
   (:data:`pattern`), with :func:`certify` checking the KKT conditions afterwards.
   Quadratically convergent; the warm start (the previous solution's active set and
   point), and the polish that makes :func:`ipm`'s answer exact.
3. :func:`equal_forces` and :func:`min_max_ratio_1d`: closed forms for the one-actuator
   objective ``N_1 = N_2 = N_3`` (one variable).

and :func:`min_max_ratio`, the quasi-convex problem ``min max_i |f_i(N)| / (w_i N_i)``
(best effort, required friction), solved by a generalised Dinkelbach iteration whose
convex sub-problems go to :func:`ipm`, polished by :func:`newton` on its own KKT system.

Active sets
-----------
A pattern is a tuple of *elements*; each contributes rows to the Jacobian ``R`` of the
active constraints (written ``c_k(x) <= 0``) and a multiplier per row:

- ``('s', i)``: cone ``i`` on its surface, ``|f_i| - k_i N_i = 0`` (1 row, ``lam >= 0``);
- ``('a', i)``: cone ``i`` at its apex, ``N_i = 0, f_i = 0`` (3 rows; the multipliers
  ``-lam`` must lie in the second-order cone);
- ``('l', i)`` / ``('u', i)``: ``N_i`` at its lower / upper limit (1 row, ``lam >= 0``);
- ``('t', i)``: ``N_i = t``, finger ``i`` carries the largest force (objective ``max``).

With ``m`` rows and ``n`` variables the solver handles ``m = n`` (a vertex: ``x`` from
the rows alone) and ``m = n - 1`` (a curve: one null direction, second-order step along
it), and on floats also ``m <= n - 2`` (full Lagrange-Newton steps: the ratio problem's
best efforts with only some fingers at the worst ratio; :mod:`._ratio_newton` does these
for a batch). Stationarity is
``c + R^T lam = 0``.

"""

import contextlib
import itertools
import math

from grasp_friction_node import _batch_sum, _ipm3, _ipm_batch, _plane, _ratio_newton, _walk
import numpy as np

#: Element kinds of an active-set pattern (see the module docstring).
SURFACE, APEX, LOWER, UPPER, TOP = 's', 'a', 'l', 'u', 't'
#: First item of a ratio "pattern" that certifies an infimum at an unbounded squeeze:
#: ``(ZERO, faces, y)`` with the active cones and the squeeze's direction.
ZERO = 'z'


class _Ops:
    """Scalar or array versions of the few non-arithmetic operations."""

    def __init__(self, batch):
        self.batch = batch
        if batch:
            self.sqrt = np.sqrt
            self.minimum = np.minimum
            self.maximum = np.maximum
            self.where = np.where
            self.abs = np.abs
            self.isfinite = np.isfinite
        else:
            self.sqrt = _fsqrt
            self.minimum = min
            self.maximum = max
            self.where = _fwhere
            self.abs = abs
            self.isfinite = math.isfinite

    def every(self, v):
        """Return whether every member satisfies ``v``."""
        return bool(np.all(v)) if self.batch else bool(v)

    def quiet(self):
        """Silence numpy's floating-point warnings (arrays); floats need nothing (~1 µs)."""
        return np.errstate(all='ignore') if self.batch else contextlib.nullcontext()


def _fsqrt(v):
    return math.sqrt(v) if v > 0.0 else 0.0


def _fwhere(cond, a, b):
    return a if cond else b


SCALAR = _Ops(False)
BATCH = _Ops(True)


# ------------------------------------------------------------------------------------
# Problem data
# ------------------------------------------------------------------------------------
class Cones:
    """
    The three friction cones ``||g_i + G_i N|| <= w_i N_i`` in component form.

    Parameters
    ----------
    g : list of 3 lists of 2 components
        ``g[i][a]``: friction of finger ``i`` at ``N = 0``, tangent axis ``a`` [scaled N].
    G : list of 3 lists of 2 lists of 3 components
        ``G[i][a][j] = d f_ia / d N_j``.
    w : list of 3 components
        Cone slopes ``k_i = mu_i / s`` (or the weights of the ratio problem).
    lo, hi : list of 3 components
        Limits on ``N_i`` [scaled N]; ``lo >= 0``, ``hi`` may be ``inf``.

    """

    __slots__ = ('g', 'G', 'w', 'lo', 'hi')

    def __init__(self, g, G, w, lo, hi):
        self.g, self.G, self.w, self.lo, self.hi = g, G, w, lo, hi

    def friction(self, N):
        """``f_i(N) = g_i + G_i N`` as ``[[f_00, f_01], [f_10, f_11], [f_20, f_21]]``."""
        g, G = self.g, self.G
        n0, n1, n2 = N[0], N[1], N[2]
        return [[g[i][a] + G[i][a][0] * n0 + G[i][a][1] * n1 + G[i][a][2] * n2
                 for a in (0, 1)] for i in range(3)]


# ------------------------------------------------------------------------------------
# Interior-point method (cold start)
# ------------------------------------------------------------------------------------
def _soc_step(ops, u0, u1, u2, d0, d1, d2):
    """Largest ``alpha`` with ``u + alpha d`` in the cone (``u`` interior); may be inf."""
    a = d0 * d0 - d1 * d1 - d2 * d2
    b = u0 * d0 - u1 * d1 - u2 * d2
    c = u0 * u0 - u1 * u1 - u2 * u2
    disc = b * b - a * c
    if ops.batch:       # (called within the interior point's errstate)
        hit = (a < 0) | ((b < 0) & (disc >= 0))
        alpha = c / (np.sqrt(np.maximum(disc, 0.0)) - b)
        return np.where(hit & (alpha >= 0), alpha, np.inf)
    if a < 0.0 or (b < 0.0 and disc >= 0.0):
        den = math.sqrt(disc if disc > 0.0 else 0.0) - b
        if den > 0.0:
            return c / den
        return 0.0
    return math.inf


def _lin_step(ops, u, d):
    if ops.batch:       # (called within the interior point's errstate)
        return np.where(d < 0, -u / d, np.inf)
    return -u / d if d < 0.0 else math.inf


class ConicProblem:
    """
    ``min c.x`` s.t. ``(a_i.x + al_i, B_i x + be_i)`` in the cone, ``D_l.x + de_l >= 0``.

    Components as in :class:`Cones`. ``c`` is a list of ``n`` floats (shared by all
    members); ``a[i]`` and ``B[i][r]`` lists of ``n`` components; ``al[i]``, ``be[i][r]``
    components; ``D[l]`` lists of ``n`` components, ``de[l]`` components.

    """

    __slots__ = ('c', 'a', 'al', 'B', 'be', 'D', 'de', 'n')

    def __init__(self, c, a, al, B, be, D, de):
        self.c, self.a, self.al, self.B, self.be, self.D, self.de = c, a, al, B, be, D, de
        self.n = len(c)


def _chol(H, n, ops):
    """Cholesky factor (lower, list of rows) of the SPD ``n x n`` matrix ``H``."""
    L = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = H[i][j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            if i == j:
                L[i][i] = ops.sqrt(ops.maximum(s, 1e-300))
            else:
                L[i][j] = s / L[j][j]
    return L


def _chol_solve(L, b, n):
    y = [None] * n
    for i in range(n):
        s = b[i]
        for k in range(i):
            s = s - L[i][k] * y[k]
        y[i] = s / L[i][i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s = s - L[k][i] * y[k]
        y[i] = s / L[i][i]
    return y


# (the interior point's stall rule, shared with the batch's)
STALL, STALL_ERR = _ipm_batch.STALL, _ipm_batch.STALL_ERR


def ipm(prob, x0, ops, *, tol=1e-10, max_iter=40):
    """
    Primal-dual interior-point method for a :class:`ConicProblem`.

    Parameters
    ----------
    prob : ConicProblem
        The problem (one grasp or a batch).
    x0 : list of n components
        Starting point (need not be feasible).
    ops : _Ops
        :data:`SCALAR` or :data:`BATCH`.
    tol : float
        Target relative KKT error (duality gap and residuals, see :func:`_residuals`).
    max_iter : int
        Iteration limit.

    Returns
    -------
    x : list of n components
    z : list of 3 lists of 3 components
        Cone multipliers (dual variables), used to guess the active set.
    zl, sl : lists of components
        Multipliers and slacks of the linear rows.
    err : component
        Relative KKT error of the returned iterate (``inf`` where the iteration broke
        down, e.g. on an infeasible member).
    iterations : int or int array

    Notes
    -----
    Nesterov-Todd scaling ``W`` with ``W z = W^-1 s = lam``; the Newton system is
    reduced to the ``n x n`` normal equations ``M^T W^-2 M dx = ...`` and refined once.
    For a cone ``s = (a.x + al, B x + be)`` the block of ``M^T W^-2 M`` is
    ``(2 v v^T - C) / eta^2`` with ``v = M^T J w`` and the fixed ``C = a a^T - B^T B``.
    A batch runs the same method on stacked arrays (:func:`._ipm_batch.ipm`), freezing
    the members that converge (or break down) while the rest iterate.

    """
    if ops.batch:
        B = _ipm_batch.members(prob, x0)
        if B == 1:
            # a batch of one (one grasp's path retrying the batch's method): floats, by
            # the batch's rules, ~10 times cheaper than arrays of one element
            return _ipm_one(prob, x0, tol, max_iter)
        # the same method on stacked arrays: a cone per call, not a component per call
        return _ipm_batch.ipm(prob, x0, tol, max_iter, B)
    Cm, state = _ipm_start(prob, x0, ops)
    with ops.quiet():
        iters = 0
        best, berr, since = state, math.inf, 0
        for _ in range(max_iter + 1):
            try:
                resid = _residuals(prob, *state, ops)
                err = resid[4]
            except (ZeroDivisionError, OverflowError, ValueError):
                break
            if err < berr:
                best, berr, since = state, err, 0
            else:
                since += 1
            if not err > tol or (since >= STALL and berr <= STALL_ERR) or iters == max_iter:
                break
            try:
                new = _ipm_step(prob, Cm, state, ops, resid=resid)
                if not all(map(math.isfinite, _flat(new))):
                    break
            except (ZeroDivisionError, OverflowError, ValueError):
                break
            state = new
            iters += 1
        return (*_unpack(best), berr, iters)


def _ipm_start(prob, x0, ops):
    """Return the fixed blocks ``C_i`` of the normal matrix and the interior point's start."""
    n = prob.n
    A, Bm = prob.a, prob.B
    L = len(prob.D)
    zero = 0.0 * x0[0]
    one = zero + 1.0
    Cm = []
    for i in range(3):
        ai, B0, B1 = A[i], Bm[i][0], Bm[i][1]
        Cm.append([[ai[p] * ai[q] - B0[p] * B0[q] - B1[p] * B1[q] for q in range(p + 1)]
                   for p in range(n)])
    x = [v + zero for v in x0]
    # start: s = M x + m pushed into the cones; z = unit points of the cones
    S = [list(_cone_val(prob, i, x)) for i in range(3)]
    Sl = [_lin_val(prob, r_, x) for r_ in range(L)]
    shift = one
    for i in range(3):
        s0, s1, s2 = S[i]
        shift = ops.maximum(shift, ops.sqrt(s1 * s1 + s2 * s2) - s0 + 1.0)
    for r_ in range(L):
        shift = ops.maximum(shift, 1.0 - Sl[r_])
    for i in range(3):
        S[i][0] = S[i][0] + shift
    Sl = [v + shift for v in Sl]
    Z = [[one, zero, zero] for _ in range(3)]
    Zl = [one for _ in range(L)]
    return Cm, (x, S, Z, Sl, Zl)


def _ipm_one(prob, x0, tol, max_iter):
    """
    :func:`ipm` on a batch of one member, in floats, by the batch's rules.

    As :func:`._ipm_batch.ipm`: a member stops at the tolerance, a non-finite error, a
    Farkas ray of its multipliers or a stall; a step that breaks down leaves it where it
    is; it returns its last iterate unless that improved on its best (then the best).
    Returns arrays of shape ``(1,)``, as a batch does.
    """
    def one(c):
        if isinstance(c, (list, tuple)):
            return [one(v) for v in c]
        return float(np.reshape(c, -1)[0]) if np.ndim(c) else float(c)
    p = ConicProblem(list(prob.c), one(prob.a), one(prob.al), one(prob.B), one(prob.be),
                     one(prob.D), one(prob.de))
    Cm, state = _ipm_start(p, one(list(x0)), SCALAR)

    def error(st):
        try:
            return _residuals(p, *st, SCALAR)
        except (ZeroDivisionError, OverflowError, ValueError):
            return None
    best, berr, since, iters = state, math.inf, 0, 0
    stuck = False
    for _ in range(max_iter):
        if not stuck:
            resid = error(state)
            err = math.nan if resid is None else resid[4]
        if err < berr:
            best, berr, since = state, err, 0
        else:
            since += 1
        if (err <= tol or not math.isfinite(err) or (since >= STALL and berr <= STALL_ERR)
                or _farkas_one(p, state, resid)):
            break
        iters += 1
        if stuck:
            continue
        try:
            new = _ipm_step(p, Cm, state, SCALAR, resid=resid)
        except (ZeroDivisionError, OverflowError, ValueError):
            new = None
        if new is not None and all(map(math.isfinite, _flat(new))):
            state = new
        else:
            # the member stays where it is (as in a batch), and so would every later step
            stuck = True
    resid = error(state)
    err = math.nan if resid is None else resid[4]
    if err < berr:
        state, err = best, berr

    def arr(c):
        return [arr(v) for v in c] if isinstance(c, (list, tuple)) else np.array([c])
    x, Z, Zl, Sl = _unpack(state)
    return arr(x), arr(Z), arr(Zl), arr(Sl), np.array([err]), np.array([iters])


def _farkas_one(prob, state, resid):
    """Whether the multipliers are a Farkas ray (floats; as :func:`._ipm_batch._farkas`)."""
    Z, Zl = state[2], state[4]
    rd = resid[2]
    bz = 0.0
    for i in range(3):
        bz += prob.al[i] * Z[i][0] + prob.be[i][0] * Z[i][1] + prob.be[i][1] * Z[i][2]
    for r_ in range(len(Zl)):
        bz += prob.de[r_] * Zl[r_]
    atz = max(abs(prob.c[j] - rd[j]) for j in range(prob.n))
    return bz < 0.0 and atz <= 1e-7 * -bz


def _unpack(state):
    x, S, Z, Sl, Zl = state
    return x, Z, Zl, Sl


def _flat(state):
    x, S, Z, Sl, Zl = state
    out = list(x) + list(Sl) + list(Zl)
    for i in range(3):
        out += S[i]
        out += Z[i]
    return out


def _cone_val(prob, i, x):
    """``(a_i.x + al_i, B_i x + be_i)``."""
    ai, B0, B1 = prob.a[i], prob.B[i][0], prob.B[i][1]
    s0, s1, s2 = prob.al[i], prob.be[i][0], prob.be[i][1]
    for j in range(prob.n):
        xj = x[j]
        s0 = s0 + ai[j] * xj
        s1 = s1 + B0[j] * xj
        s2 = s2 + B1[j] * xj
    return s0, s1, s2


def _cone_lin(prob, i, x):
    """Linear part ``(a_i.x, B_i x)``."""
    ai, B0, B1 = prob.a[i], prob.B[i][0], prob.B[i][1]
    s0 = ai[0] * x[0]
    s1 = B0[0] * x[0]
    s2 = B1[0] * x[0]
    for j in range(1, prob.n):
        xj = x[j]
        s0 = s0 + ai[j] * xj
        s1 = s1 + B0[j] * xj
        s2 = s2 + B1[j] * xj
    return s0, s1, s2


def _lin_val(prob, r_, x):
    s = prob.de[r_]
    Dl = prob.D[r_]
    for j in range(prob.n):
        s = s + Dl[j] * x[j]
    return s


def _lin_lin(prob, r_, x):
    Dl = prob.D[r_]
    s = Dl[0] * x[0]
    for j in range(1, prob.n):
        s = s + Dl[j] * x[j]
    return s


def _ipm_step(prob, Cm, state, ops, refine=True, resid=None):
    """One Mehrotra predictor-corrector step; returns the new state."""
    x, S, Z, Sl, Zl = state
    n = prob.n
    A, Bm, Dm = prob.a, prob.B, prob.D
    L = len(Dm)
    rngn, rngL = range(n), range(L)
    sqrt = ops.sqrt
    rp, rpl, rd, gap, err = resid if resid is not None else _residuals(prob, *state, ops)
    mu = gap / (3 + L)
    zero = 0.0 * x[0]
    one = zero + 1.0
    # Nesterov-Todd scaling and the normal matrix
    ETA, W, LAM = [], [], []
    H = [[zero] * (p + 1) for p in rngn]
    for i in range(3):
        s0, s1, s2 = S[i]
        z0, z1, z2 = Z[i]
        ss = sqrt(s0 * s0 - s1 * s1 - s2 * s2)
        zs = sqrt(z0 * z0 - z1 * z1 - z2 * z2)
        a0, a1, a2 = s0 / ss, s1 / ss, s2 / ss
        b0, b1, b2 = z0 / zs, z1 / zs, z2 / zs
        gam2 = 2.0 * sqrt((1.0 + a0 * b0 + a1 * b1 + a2 * b2) * 0.5)
        w0, w1, w2 = (a0 + b0) / gam2, (a1 - b1) / gam2, (a2 - b2) / gam2
        eta = sqrt(ss / zs)
        t = w1 * z1 + w2 * z2
        cc = z0 + t / (1.0 + w0)
        LAM.append((eta * (w0 * z0 + t), eta * (z1 + cc * w1), eta * (z2 + cc * w2)))
        ETA.append(eta)
        W.append((w0, w1, w2))
        ai, B0, B1 = A[i], Bm[i][0], Bm[i][1]
        v = [ai[j] * w0 - B0[j] * w1 - B1[j] * w2 for j in rngn]
        ie2 = 1.0 / (eta * eta)
        Ci = Cm[i]
        for p in rngn:
            vp2 = 2.0 * v[p]
            Hp, Cp = H[p], Ci[p]
            for q in range(p + 1):
                Hp[q] = Hp[q] + (vp2 * v[q] - Cp[q]) * ie2
    LAML, DL, SDL = [], [], []
    for r_ in rngL:
        LAML.append(sqrt(Sl[r_] * Zl[r_]))
        dl = Zl[r_] / Sl[r_]
        DL.append(dl)
        SDL.append(sqrt(dl))
        Dl = Dm[r_]
        for p in rngn:
            Hp, dp = H[p], Dl[p] * dl
            for q in range(p + 1):
                Hp[q] = Hp[q] + dp * Dl[q]
    Hf = [[H[max(p, q)][min(p, q)] for q in rngn] for p in rngn]
    reg = zero
    for p in rngn:
        reg = ops.maximum(reg, ops.abs(Hf[p][p]))
    for p in rngn:
        # keeps the factorisation defined on degenerate members
        Hf[p][p] = Hf[p][p] + 1e-13 * reg + 1e-300
    Lc = _chol(Hf, n, ops)

    def winv(i, u0, u1, u2):
        w0, w1, w2 = W[i]
        t = -(w1 * u1 + w2 * u2)
        cc = u0 + t / (1.0 + w0)
        ie = 1.0 / ETA[i]
        return (w0 * u0 + t) * ie, (u1 - cc * w1) * ie, (u2 - cc * w2) * ie

    def winv2(i, u0, u1, u2):
        w0, w1, w2 = W[i]
        p = w0 * u0 - w1 * u1 - w2 * u2
        ie2 = 1.0 / (ETA[i] * ETA[i])
        return ((2.0 * w0 * p - u0) * ie2, (u1 - 2.0 * w1 * p) * ie2,
                (u2 - 2.0 * w2 * p) * ie2)

    def direction(what, whatl):
        T = []
        for i in range(3):
            a_ = winv(i, *what[i])
            b_ = winv2(i, *rp[i])
            T.append((a_[0] + b_[0], a_[1] + b_[1], a_[2] + b_[2]))
        Tl = [SDL[r_] * whatl[r_] + DL[r_] * rpl[r_] for r_ in rngL]
        rhs = []
        for j in rngn:
            v = -rd[j]
            for i in range(3):
                t = T[i]
                v = v + A[i][j] * t[0] + Bm[i][0][j] * t[1] + Bm[i][1][j] * t[2]
            for r_ in rngL:
                v = v + Dm[r_][j] * Tl[r_]
            rhs.append(v)
        dx = _chol_solve(Lc, rhs, n)
        if not refine:
            return _finish_direction(dx, T, Tl)
        # one step of iterative refinement on M^T dz = rd
        e = list(rd)
        for i in range(3):
            q = winv2(i, *_cone_lin(prob, i, dx))
            t = T[i]
            d0, d1, d2 = t[0] - q[0], t[1] - q[1], t[2] - q[2]
            for j in rngn:
                e[j] = e[j] - A[i][j] * d0 - Bm[i][0][j] * d1 - Bm[i][1][j] * d2
        for r_ in rngL:
            dzl = Tl[r_] - DL[r_] * _lin_lin(prob, r_, dx)
            for j in rngn:
                e[j] = e[j] - Dm[r_][j] * dzl
        corr = _chol_solve(Lc, e, n)
        return _finish_direction([dx[j] - corr[j] for j in rngn], T, Tl)

    def _finish_direction(dx, T, Tl):
        dS, dZ = [], []
        for i in range(3):
            m_ = _cone_lin(prob, i, dx)
            rpi = rp[i]
            dS.append((m_[0] - rpi[0], m_[1] - rpi[1], m_[2] - rpi[2]))
            q = winv2(i, *m_)
            t = T[i]
            dZ.append((t[0] - q[0], t[1] - q[1], t[2] - q[2]))
        dSl, dZl = [], []
        for r_ in rngL:
            m_ = _lin_lin(prob, r_, dx)
            dSl.append(m_ - rpl[r_])
            dZl.append(Tl[r_] - DL[r_] * m_)
        return dx, dS, dZ, dSl, dZl

    def steplen(dS, dZ, dSl, dZl):
        alpha = one
        for i in range(3):
            alpha = ops.minimum(alpha, _soc_step(ops, *S[i], *dS[i]))
            alpha = ops.minimum(alpha, _soc_step(ops, *Z[i], *dZ[i]))
        for r_ in rngL:
            alpha = ops.minimum(alpha, _lin_step(ops, Sl[r_], dSl[r_]))
            alpha = ops.minimum(alpha, _lin_step(ops, Zl[r_], dZl[r_]))
        return alpha

    # predictor: d = -lam o lam, so lam \ d = -lam
    dx, dS, dZ, dSl, dZl = direction([(-a, -b, -c) for a, b, c in LAM], [-v for v in LAML])
    aa = steplen(dS, dZ, dSl, dZl)
    gap_a = zero
    for i in range(3):
        s, z, ds, dz = S[i], Z[i], dS[i], dZ[i]
        for r in range(3):
            gap_a = gap_a + (s[r] + aa * ds[r]) * (z[r] + aa * dz[r])
    for r_ in rngL:
        gap_a = gap_a + (Sl[r_] + aa * dSl[r_]) * (Zl[r_] + aa * dZl[r_])
    sig = gap_a / gap
    smu = ops.minimum(ops.maximum(sig * sig * sig, 0.0), 1.0) * mu
    # corrector: d = -lam o lam - (W^-1 ds_a) o (W dz_a) + sigma mu e, W dz_a = -lam - W^-1 ds_a
    what = []
    for i in range(3):
        q0, q1, q2 = winv(i, *dS[i])
        l0, l1, l2 = LAM[i]
        p0, p1, p2 = -l0 - q0, -l1 - q1, -l2 - q2
        d0 = smu - (l0 * l0 + l1 * l1 + l2 * l2) - (q0 * p0 + q1 * p1 + q2 * p2)
        d1 = -2.0 * l0 * l1 - (q0 * p1 + p0 * q1)
        d2 = -2.0 * l0 * l2 - (q0 * p2 + p0 * q2)
        v0 = (l0 * d0 - l1 * d1 - l2 * d2) / (l0 * l0 - l1 * l1 - l2 * l2)   # lam \ d
        what.append((v0, (d1 - v0 * l1) / l0, (d2 - v0 * l2) / l0))
    whatl = []
    for r_ in rngL:
        q = SDL[r_] * dSl[r_]
        lm = LAML[r_]
        whatl.append((smu - lm * lm + q * (lm + q)) / lm)
    dx, dS, dZ, dSl, dZl = direction(what, whatl)
    alpha = ops.minimum(one, 0.99 * steplen(dS, dZ, dSl, dZl))
    x = [x[j] + alpha * dx[j] for j in rngn]
    S = [[s[r] + alpha * ds[r] for r in range(3)] for s, ds in zip(S, dS)]
    Z = [[z[r] + alpha * dz[r] for r in range(3)] for z, dz in zip(Z, dZ)]
    Sl = [Sl[r_] + alpha * dSl[r_] for r_ in rngL]
    Zl = [Zl[r_] + alpha * dZl[r_] for r_ in rngL]
    return x, S, Z, Sl, Zl


def _residuals(prob, x, S, Z, Sl, Zl, ops):
    """Residuals ``s - M x - m``, ``c - M^T z``, gap ``s.z`` and the relative KKT error."""
    n = prob.n
    c, A, al, Bm, be, Dm, de = prob.c, prob.a, prob.al, prob.B, prob.be, prob.D, prob.de
    L = len(Dm)
    rp = []
    mnorm = 1.0
    xnorm = 1.0
    for j in range(n):
        xnorm = ops.maximum(xnorm, ops.abs(x[j]))
    for i in range(3):
        ai, B0, B1 = A[i], Bm[i][0], Bm[i][1]
        m0, m1, m2 = al[i], be[i][0], be[i][1]
        mnorm = ops.maximum(mnorm, ops.maximum(ops.abs(m0), ops.maximum(
            ops.abs(m1), ops.abs(m2))))
        for j in range(n):
            xj = x[j]
            m0 = m0 + ai[j] * xj
            m1 = m1 + B0[j] * xj
            m2 = m2 + B1[j] * xj
        s = S[i]
        rp.append((s[0] - m0, s[1] - m1, s[2] - m2))
    rpl = []
    for r_ in range(L):
        v = de[r_]
        mnorm = ops.maximum(mnorm, ops.abs(v))
        for j in range(n):
            v = v + Dm[r_][j] * x[j]
        rpl.append(Sl[r_] - v)
    rd = []
    for j in range(n):
        v = c[j]
        for i in range(3):
            z = Z[i]
            v = v - A[i][j] * z[0] - Bm[i][0][j] * z[1] - Bm[i][1][j] * z[2]
        for r_ in range(L):
            v = v - Dm[r_][j] * Zl[r_]
        rd.append(v)
    gap = 0.0
    for i in range(3):
        s, z = S[i], Z[i]
        gap = gap + s[0] * z[0] + s[1] * z[1] + s[2] * z[2]
    for r_ in range(L):
        gap = gap + Sl[r_] * Zl[r_]
    pobj = 0.0
    for j in range(n):
        pobj = pobj + c[j] * x[j]
    err_p = 0.0
    for r in rp:
        for v in r:
            err_p = ops.maximum(err_p, ops.abs(v))
    for v in rpl:
        err_p = ops.maximum(err_p, ops.abs(v))
    err_d = 0.0
    for v in rd:
        err_d = ops.maximum(err_d, ops.abs(v))
    cnorm = max(1.0, max(abs(v) for v in c))
    err = ops.maximum(ops.maximum(gap / ops.maximum(1.0, ops.abs(pobj)),
                                  err_p / (mnorm * xnorm)), err_d / cnorm)
    return rp, rpl, rd, gap, err


# ------------------------------------------------------------------------------------
# Active-set Newton (warm start and polish)
# ------------------------------------------------------------------------------------
#: Problem kinds for :func:`newton`: ``x = N`` with ``c = (1, 1, 1)``; ``x = (N, t)``
#: with ``c = e_t`` and the rows ``N_i - t <= 0``; ``x = (N, rho)`` with ``c = e_rho`` and
#: cones ``|f_i| <= rho w_i N_i`` (the min-max ratio problem).
SUM, MAX, RATIO = 'sum', 'max', 'ratio'

_C = {SUM: (1.0, 1.0, 1.0), MAX: (0.0, 0.0, 0.0, 1.0), RATIO: (0.0, 0.0, 0.0, 1.0)}


def pattern_rows(pattern):
    """Count the Jacobian rows of an active-set ``pattern``."""
    return sum(3 if el[0] == APEX else 1 for el in pattern)


def _evaluate(cones, kind, pattern, x, f, ops):
    """Rows, residuals and surface data of the active constraints at ``x``."""
    n = 3 if kind == SUM else 4
    rho = x[3] if kind == RATIO else 1.0
    zero = 0.0 * x[0]
    rows, res, surf = [], [], []
    w, G = cones.w, cones.G
    for el in pattern:
        typ, i = el
        if typ == SURFACE:
            f0, f1 = f[i]
            r = ops.sqrt(f0 * f0 + f1 * f1)
            u0, u1 = f0 / r, f1 / r
            Gi0, Gi1 = G[i][0], G[i][1]
            row = [Gi0[0] * u0 + Gi1[0] * u1, Gi0[1] * u0 + Gi1[1] * u1,
                   Gi0[2] * u0 + Gi1[2] * u1]
            row[i] = row[i] - rho * w[i]
            if n == 4:
                row.append(-w[i] * x[i] if kind == RATIO else zero)
            rows.append(row)
            res.append(r - rho * w[i] * x[i])
            # Hessian of |f_i| in N: G^T q q^T G / r, q = (-u1, u0)
            qG = (Gi1[0] * u0 - Gi0[0] * u1, Gi1[1] * u0 - Gi0[1] * u1,
                  Gi1[2] * u0 - Gi0[2] * u1)
            surf.append((len(rows) - 1, i, qG, r))
        elif typ == APEX:
            row = [zero] * n
            row[i] = zero + rho * w[i]
            if kind == RATIO:
                row[3] = w[i] * x[i]
            rows.append(row)
            res.append(rho * w[i] * x[i])
            for a in (0, 1):
                row = [zero + G[i][a][j] for j in range(3)]
                if n == 4:
                    row.append(zero)
                rows.append(row)
                res.append(f[i][a])
        else:
            row = [zero] * n
            if typ == LOWER:
                row[i] = zero - 1.0
                res.append(cones.lo[i] - x[i])
            elif typ == UPPER:
                row[i] = zero + 1.0
                res.append(x[i] - cones.hi[i])
            else:               # TOP: N_i - t <= 0
                row[i] = zero + 1.0
                row[3] = zero - 1.0
                res.append(x[i] - x[3])
            rows.append(row)
    return rows, res, surf


def _dot(a, b):
    s = a[0] * b[0]
    for k in range(1, len(a)):
        s = s + a[k] * b[k]
    return s


def _null(rows, n):
    """Return a vector orthogonal to the ``n - 1`` rows (generalised cross product)."""
    if n == 3:
        a, b = rows
        return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    a, b, c = rows

    def det3(i, j, k):
        return (a[i] * (b[j] * c[k] - b[k] * c[j]) - a[j] * (b[i] * c[k] - b[k] * c[i])
                + a[k] * (b[i] * c[j] - b[j] * c[i]))
    return [det3(1, 2, 3), -det3(0, 2, 3), det3(0, 1, 3), -det3(0, 1, 2)]


def _hess_vec(cones, kind, surf, lam, v):
    """``sum_surfaces lam_k Hess(c_k) v`` (the Hessian of the Lagrangian times ``v``)."""
    n = len(v)
    out = [0.0 * v[0]] * n
    for (k, i, qG, r) in surf:
        t = lam[k] * (qG[0] * v[0] + qG[1] * v[1] + qG[2] * v[2]) / r
        out[0] = out[0] + t * qG[0]
        out[1] = out[1] + t * qG[1]
        out[2] = out[2] + t * qG[2]
        if kind == RATIO:
            out[i] = out[i] - lam[k] * cones.w[i] * v[3]
            out[3] = out[3] - lam[k] * cones.w[i] * v[i]
    return out


def _gram_solve(rows, b, ops):
    m = len(rows)
    gram = [[_dot(rows[p], rows[q]) for q in range(m)] for p in range(m)]
    return _chol_solve(_chol(gram, m, ops), b, m)


def _multipliers(rows, c, ops):
    """Least-squares ``lam`` with ``c + R^T lam = 0``."""
    return [-v for v in _gram_solve(rows, [_dot(rw, c) for rw in rows], ops)]


def _hessian(cones, kind, surf, lam, n):
    """Return the Hessian of the Lagrangian as an ``(n, n)`` array (floats)."""
    H = np.empty((n, n))
    for q in range(n):
        e = [0.0] * n
        e[q] = 1.0
        H[:, q] = _hess_vec(cones, kind, surf, lam, e)
    return H


def _kkt_step(cones, kind, rows, res, surf, lam, c):
    """
    Lagrange-Newton step of a pattern with ``m <= n - 2`` rows (floats).

    Solves ``[H R^T; R 0] [dx; lam+] = [-c; -res]`` with ``H`` the Hessian of the
    Lagrangian at ``lam``; returns ``(dx, lam+)``. Raises ``ValueError`` when the system is
    singular (the pattern does not describe a regular point).

    """
    n, m = len(c), len(rows)
    K = np.zeros((n + m, n + m))
    K[:n, :n] = _hessian(cones, kind, surf, lam, n)
    K[n:, :n] = rows
    K[:n, n:] = K[n:, :n].T
    sol = np.linalg.solve(K, np.array([-v for v in c] + [-r for r in res])).tolist()
    if not all(map(math.isfinite, sol)):
        raise ValueError('singular KKT system')
    return sol[:n], sol[n:]


def newton(cones, kind, pattern, x, ops, *, lam=None, max_iter=20, tol=1e-13):
    """
    Newton's method on the KKT system of the active set ``pattern``.

    Parameters
    ----------
    cones : Cones
        The problem data.
    kind : {'sum', 'max', 'ratio'}
        Which problem (see :data:`SUM`).
    pattern : tuple of elements
        With ``m`` rows (:func:`pattern_rows`), ``m == n`` or ``m == n - 1``; with floats
        also ``0 < m <= n - 2`` (a batch: :mod:`._ratio_newton`).
    x : list of n components
        Starting point (the previous solution when warm).
    ops : _Ops
        :data:`SCALAR` or :data:`BATCH`.
    lam : list of m components, optional
        Multiplier estimates (for the second-order terms: the step along a curve, the
        Lagrange-Newton step); least squares at ``x`` if not given.
    max_iter : int
        Iteration limit.
    tol : float
        Stop when the step is below ``tol`` relative to ``max(1, |x|)``.

    Returns
    -------
    x : list of n components
    lam : list of m components
        Least-squares multipliers at the final point.
    iterations : int
    converged : bool or bool array
        Whether the last step was below ``tol`` (per member in a batch). Callers certify
        only converged points: the certificate's tolerance is relative to ``max(1, |x|)``,
        and on a nearly degenerate set (the thin second stage of ``'max'``) a point still
        1e-5 from the optimum, after ``max_iter`` steps, had passed it with scaled forces
        below one (its cones then 4e-9 off, relative to the forces in newtons).

    Notes
    -----
    ``m == n``: ``x`` solves the active constraints alone (a vertex), ``dx = -R^-1 r``.
    ``m == n - 1``: the solution lies on a curve with tangent ``z`` (``R z = 0``); the
    step is ``dx = dp + alpha z`` with ``dp = -R^+ r`` and ``alpha`` from stationarity
    along the curve, ``z.(c + H dx) = 0``, ``H`` the Hessian of the Lagrangian.
    ``m <= n - 2``: a surface of dimension ``n - m``, full Lagrange-Newton steps
    (:func:`_kkt_step`). Raises ``ZeroDivisionError``/``ValueError`` (floats) or gives NaN
    (arrays) when the pattern does not describe a regular point; :func:`certify` then
    fails.

    """
    c = _C[kind]
    n = len(c)
    m = pattern_rows(pattern)
    if m not in (n, n - 1) and (ops.batch or not 0 < m < n):
        raise ValueError(f'pattern {pattern} has {m} rows for {n} variables')
    x = list(x)
    it = 0
    small = False
    for it in range(1, max_iter + 1):
        f = cones.friction(x)
        rows, res, surf = _evaluate(cones, kind, pattern, x, f, ops)
        if m < n - 1:
            if lam is None:
                lam = _multipliers(rows, c, ops)
            dx, lam = _kkt_step(cones, kind, rows, res, surf, lam, c)
        else:
            y = _gram_solve(rows, [-r for r in res], ops)
            dx = [_dot([rw[j] for rw in rows], y) for j in range(n)]
        if m == n - 1:
            if lam is None:
                lam = _multipliers(rows, c, ops)
            z = _null(rows, n)
            Hz = _hess_vec(cones, kind, surf, lam, z)
            Hd = _hess_vec(cones, kind, surf, lam, dx)
            alpha = -(_dot(z, c) + _dot(z, Hd)) / _dot(z, Hz)
            dx = [dx[j] + alpha * z[j] for j in range(n)]
            Hd = [Hd[j] + alpha * Hz[j] for j in range(n)]
            lam = [-v for v in _gram_solve(rows, [_dot(rw, [c[j] + Hd[j] for j in range(n)])
                                                  for rw in rows], ops)]
        x = [x[j] + dx[j] for j in range(n)]
        step = ops.abs(dx[0])
        scale = ops.maximum(1.0, ops.abs(x[0]))
        for j in range(1, n):
            step = ops.maximum(step, ops.abs(dx[j]))
            scale = ops.maximum(scale, ops.abs(x[j]))
        small = ~(step > tol * scale) if ops.batch else not step > tol * scale
        if ops.every(small) if ops.batch else small:
            break
    f = cones.friction(x)
    rows, res, surf = _evaluate(cones, kind, pattern, x, f, ops)
    return x, _multipliers(rows, c, ops), it, small


def certify(cones, kind, pattern, x, lam, ops, *, tol=1e-9):
    """
    Check the KKT conditions of an active-set solution.

    Parameters
    ----------
    cones : Cones
        The problem data.
    kind : {'sum', 'max', 'ratio'}
        Which problem.
    pattern : tuple of elements
        The active set.
    x : list of n components
        The point to certify.
    lam : list of m components
        Multipliers (from :func:`newton`).
    ops : _Ops
        :data:`SCALAR` or :data:`BATCH`.
    tol : float
        Relative tolerance (forces are scaled to order one, multipliers are
        dimensionless).

    Returns
    -------
    ok : bool or bool array
        Active constraints hold, every other constraint holds, multipliers have the right
        signs (apex multipliers in the cone) and ``c + R^T lam = 0``, all within ``tol``:
        ``x`` is optimal (the problem is convex, or quasi-convex with this certificate for
        ``'ratio'``, see :func:`min_max_ratio`).
    violated : element or None
        (Scalar mode) the most violated inactive constraint.
    negative : int or None
        (Scalar mode) index in ``pattern`` of the most negative multiplier.

    """
    c = _C[kind]
    n = len(c)
    rho = x[3] if kind == RATIO else 1.0
    f = cones.friction(x)
    rows, res, surf = _evaluate(cones, kind, pattern, x, f, ops)
    scale = ops.maximum(1.0, ops.abs(x[0]))
    for j in range(1, 3):
        scale = ops.maximum(scale, ops.abs(x[j]))
    ptol = tol * scale
    # (every test written so that NaN fails it: dependent rows give inf multipliers, and
    # their stationarity residual inf - inf had passed a 'max' second stage 10 % above
    # its least total)
    ok = True
    for r in res:
        ok = (ok & (ops.abs(r) <= ptol)) if ops.batch else (ok and abs(r) <= ptol)
    for j in range(n):
        v = c[j]
        for k, rw in enumerate(rows):
            v = v + rw[j] * lam[k]
        if kind == RATIO and j < 3:
            # the ratio's multipliers scale like 1 / N (sum lam_i w_i N_i = 1): its force
            # components are checked relative to that, else large forces pass too easily
            v = v * scale
        ok = (ok & (ops.abs(v) <= tol)) if ops.batch else (ok and abs(v) <= tol)
    # surfaces need a defined gradient: |f_i| well away from zero
    for (k, i, qG, r) in surf:
        good = r > 1e-7 * scale
        ok = (ok & good) if ops.batch else (ok and good)
    active = {}
    k = 0
    for idx, el in enumerate(pattern):
        active[el] = (idx, k)
        k += 3 if el[0] == APEX else 1
    violated, negative = None, None
    worst_v, worst_n = ptol, -tol
    for i in range(3):
        if (SURFACE, i) in active or (APEX, i) in active:
            continue
        v = ops.sqrt(f[i][0] * f[i][0] + f[i][1] * f[i][1]) - rho * cones.w[i] * x[i]
        if ops.batch:
            ok = ok & (v <= ptol)
        elif not v <= worst_v:
            worst_v, violated = v, (SURFACE, i)
    for i in range(3):
        checks = [((LOWER, i), cones.lo[i] - x[i]), ((UPPER, i), x[i] - cones.hi[i])]
        if kind == MAX:
            checks.append(((TOP, i), x[i] - x[3]))
        for el, v in checks:
            if el in active:
                continue
            if ops.batch:
                ok = ok & (v <= ptol)
            elif not v <= worst_v:
                worst_v, violated = v, el
    for el, (idx, k) in active.items():
        if el[0] == APEX:
            z0, z1, z2 = -lam[k], -lam[k + 1], -lam[k + 2]
            v = z0 - ops.sqrt(z1 * z1 + z2 * z2)
        else:
            v = lam[k]
        if kind == RATIO:
            # relative to 1 / |N| too, as the stationarity rows above (a walk that climbs
            # towards an infimum at infinity passed a -6e-10 multiplier at N ~ 2.5e4)
            v = v * scale
        if ops.batch:
            ok = ok & (v >= -tol) & (v < math.inf)
        elif not (v >= worst_n and v < math.inf):      # (NaN or inf: dependent rows)
            worst_n, negative = v, idx
    if ops.batch:
        for v in x:
            ok = ok & np.isfinite(v)
        return ok, None, None
    ok = ok and violated is None and negative is None
    return ok, violated, negative


def strict_minimum(cones, kind, pattern, x, *, tol=1e-7):
    """
    Whether a certified active-set solution is a strict local minimum (floats).

    Second-order sufficient conditions: linearly independent active rows, every
    multiplier above ``tol`` (apex multipliers inside their cone by ``tol``) and the
    Hessian of the Lagrangian positive definite on the null space of the active rows (its
    least eigenvalue above ``tol`` times the Hessian's largest entry). For ``'ratio'`` this
    makes the minimiser unique: the points where the worst ratio is least form a convex
    set, and a strict local minimum is isolated in it.

    """
    c = _C[kind]
    n = len(c)
    f = cones.friction(x)
    rows, res, surf = _evaluate(cones, kind, pattern, x, f, SCALAR)
    lam = _multipliers(rows, c, SCALAR)
    k = 0
    for el in pattern:
        if el[0] == APEX:
            if not -lam[k] - math.hypot(lam[k + 1], lam[k + 2]) > tol:
                return False
            k += 3
        else:
            if not lam[k] > tol:
                return False
            k += 1
    m = len(rows)
    R = np.array(rows, dtype=float)
    sv, vt = np.linalg.svd(R)[1:]
    if m > n or not sv[-1] > 1e-9 * sv[0]:
        return False
    if m == n:
        return True
    Z = vt[m:].T
    H = _hessian(cones, kind, surf, lam, n)
    red = Z.T @ (0.5 * (H + H.T)) @ Z
    return bool(np.linalg.eigvalsh(red)[0] > tol * max(1.0, float(np.abs(H).max())))


def max_newton(cones, pattern, x, max_iter=10):
    """
    Newton's method on a vertex or edge of ``'max'`` in ``(N, t)``, certified (floats).

    ``pattern`` holds four rows (a vertex: Newton on the four equations) or three (an
    edge: the curve step of :func:`newton`, back onto the rows plus the stationary step
    along the curve's tangent ``z`` with the Hessian of the Lagrangian), of surfaces, top
    rows and force limits (no apex); ``x`` is the start ``(N, t)``. Steps are capped at
    :data:`._walk.STEP_CAP` of ``|x|`` (a full step can jump to another intersection of
    the quadrics, where the certificate fails: forces far below the load's scale had).
    Returns ``(x, strict, iterations)`` where the point is converged (last step below
    ``1e-13`` relative) and passes :func:`certify`, else ``None``. ``strict`` is the
    test of :func:`strict_minimum` (every multiplier above ``1e-7``, the rows
    independent, on an edge ``z^T H z`` above ``1e-7`` times the Hessian's largest
    entry): then the point is stage 1's only minimiser.
    """
    out = _max_point(cones, pattern, x, max_iter)
    if out is None:
        return None
    x, lam, strict, its = out
    if not certify(cones, MAX, pattern, x, lam, SCALAR)[0]:
        return None
    return x, strict, its


def _max_point(cones, pattern, x, max_iter):
    """
    Newton on a ``'max'`` vertex or edge (:func:`max_newton`), not certified.

    Returns ``(x, lam, strict, iterations)`` where converged, else ``None``: ``lam`` the
    multipliers at ``x`` (solved, or least squares on an edge), ``strict`` the tests of
    :func:`strict_minimum` (to be taken only with a passed certificate).
    """
    m = len(pattern)
    if m not in (3, 4) or any(el[0] == APEX for el in pattern):
        return None
    g, G, w, lo, hi = cones.g, cones.G, cones.w, cones.lo, cones.hi
    x = list(x)
    conv = False
    its = 0
    try:
        for its in range(1, max_iter + 1):
            rows, res, surf = _max_rows(g, G, w, lo, hi, pattern, x)
            if m == 4:
                dx = _solve4(rows, [-r for r in res])
            else:
                dx = _max_curve_step(rows, res, surf)[0]
                if dx is None:
                    return None
            top = max(abs(x[0]), abs(x[1]), abs(x[2]), abs(x[3]))
            dm = max(abs(dx[0]), abs(dx[1]), abs(dx[2]), abs(dx[3]))
            sc = 1.0 if dm <= _walk.STEP_CAP * top else _walk.STEP_CAP * top / dm
            x = [x[j] + sc * dx[j] for j in range(4)]
            if sc == 1.0 and dm <= 1e-13 * max(1.0, top):
                conv = True
                break
        if not conv:
            return None
        rows, res, surf = _max_rows(g, G, w, lo, hi, pattern, x)
        if m == 4:
            lam = _solve4([[rows[k][j] for k in range(4)] for j in range(4)],
                          [0.0, 0.0, 0.0, -1.0])
            curv, vol = math.inf, abs(_det4(rows))
        else:
            _, lam, curv, vol = _max_curve_step(rows, res, surf)
    except (ZeroDivisionError, ValueError, OverflowError):
        return None
    # (the rows' independence as strict_minimum's singular values: the volume they span,
    # the determinant of a vertex, the length of an edge's generalised cross product)
    norms = 1.0
    for rw in rows:
        norms *= math.sqrt(rw[0] * rw[0] + rw[1] * rw[1] + rw[2] * rw[2] + rw[3] * rw[3])
    strict = min(lam) > 1e-7 and vol > 1e-9 * norms and curv > 0.0
    return x, lam, strict, its


def _max_rows(g, G, w, lo, hi, pattern, x):
    """
    Rows, residuals and surface data of a ``'max'`` pattern at ``x = (N, t)`` (floats).

    ``surf`` holds ``(row, qG, |f_i|)`` per surface: the Hessian of ``|f_i|`` in ``N`` is
    ``qG qG^T / |f_i|`` (``qG = G_i^T q``, ``q`` the unit normal to ``f_i``).
    """
    rows, res, surf = [], [], []
    for typ, i in pattern:
        if typ == SURFACE:
            Gi0, Gi1 = G[i][0], G[i][1]
            f0 = g[i][0] + Gi0[0] * x[0] + Gi0[1] * x[1] + Gi0[2] * x[2]
            f1 = g[i][1] + Gi1[0] * x[0] + Gi1[1] * x[1] + Gi1[2] * x[2]
            r = math.sqrt(f0 * f0 + f1 * f1)
            u0, u1 = f0 / r, f1 / r
            row = [Gi0[0] * u0 + Gi1[0] * u1, Gi0[1] * u0 + Gi1[1] * u1,
                   Gi0[2] * u0 + Gi1[2] * u1, 0.0]
            row[i] -= w[i]
            res.append(r - w[i] * x[i])
            surf.append((len(rows), (Gi1[0] * u0 - Gi0[0] * u1, Gi1[1] * u0 - Gi0[1] * u1,
                                     Gi1[2] * u0 - Gi0[2] * u1), r))
        elif typ == TOP:
            row = [0.0, 0.0, 0.0, -1.0]
            row[i] = 1.0
            res.append(x[i] - x[3])
        elif typ == LOWER:
            row = [0.0, 0.0, 0.0, 0.0]
            row[i] = -1.0
            res.append(lo[i] - x[i])
        else:
            row = [0.0, 0.0, 0.0, 0.0]
            row[i] = 1.0
            res.append(x[i] - hi[i])
        rows.append(row)
    return rows, res, surf


def _max_curve_step(rows, res, surf):
    """
    Return the curve step on three rows of ``'max'``: ``(dx, lam, z^T H z, vol)`` (floats).

    ``lam`` are the least-squares multipliers (``c + R^T lam = 0`` as nearly as may be,
    ``c = e_t``) and ``H`` the Hessian of the Lagrangian (``N`` block only); ``dx`` is the
    least-norm step back onto the rows plus the step along the unit tangent ``z`` that is
    stationary on the model, None where that model is not convex along ``z``. ``vol`` is
    the rows' 3-volume, the length of their generalised cross product (:func:`_null`).
    """
    L = _chol([[_dot(a, b) for b in rows] for a in rows], 3, SCALAR)
    y = _chol_solve(L, [-r for r in res], 3)
    lam = _chol_solve(L, [-rw[3] for rw in rows], 3)
    dp = [sum(rows[k][j] * y[k] for k in range(3)) for j in range(4)]
    z = _null(rows, 4)
    zn = math.sqrt(sum(v * v for v in z))
    z = [v / zn for v in z]
    # H v = sum over surfaces lam_k qG (qG . v) / r, in N only
    Hz, Hp = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    big = 0.0
    for k, qG, r in surf:
        a = lam[k] / r
        tz = a * (qG[0] * z[0] + qG[1] * z[1] + qG[2] * z[2])
        tp = a * (qG[0] * dp[0] + qG[1] * dp[1] + qG[2] * dp[2])
        for j in range(3):
            Hz[j] += tz * qG[j]
            Hp[j] += tp * qG[j]
        big += abs(a) * max(abs(qG[0]), abs(qG[1]), abs(qG[2])) ** 2
    curv = z[0] * Hz[0] + z[1] * Hz[1] + z[2] * Hz[2]
    if not curv > 1e-7 * max(1.0, big):
        return None, lam, -1.0, zn
    alpha = -(z[3] + z[0] * Hp[0] + z[1] * Hp[1] + z[2] * Hp[2]) / curv
    return [dp[j] + alpha * z[j] for j in range(4)], lam, curv, zn


def _det4(M):
    """Return the determinant of a 4x4 matrix (lists), by cofactors of the first row."""
    def det3(a, b, c):
        return (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                + a[2] * (b[0] * c[1] - b[1] * c[0]))
    out = 0.0
    for j in range(4):
        minor = [[M[r][c] for c in range(4) if c != j] for r in (1, 2, 3)]
        out += (-1.0) ** j * M[0][j] * det3(*minor)
    return out


def strict_batch(cones, kind, code, x, *, tol=1e-7):
    """
    :func:`strict_minimum` for batch members that share the active set ``code`` (arrays).

    ``cones`` and ``x`` (a list of ``n`` arrays) hold those members only; returns a bool
    array, False where the tests cannot be made (non-finite rows, more rows than variables).
    """
    pattern = decode(int(code))
    c = _C[kind]
    n = len(c)
    B = np.shape(x[0])
    with np.errstate(all='ignore'):
        f = cones.friction(x)
        rows, res, surf = _evaluate(cones, kind, pattern, x, f, BATCH)
        m = len(rows)
        if not m or m > n:
            return np.zeros(B, bool)
        lam = _multipliers(rows, c, BATCH)
        ok = np.ones(B, bool)
        k = 0
        for el in pattern:
            if el[0] == APEX:
                ok &= -lam[k] - np.hypot(lam[k + 1], lam[k + 2]) > tol
                k += 3
            else:
                ok &= lam[k] > tol
                k += 1
        R = np.stack([np.stack(np.broadcast_arrays(*(v + 0.0 * x[0] for v in rw)), -1)
                      for rw in rows], -2)
        fin = np.isfinite(R).all(axis=(-2, -1))
        R = np.where(fin[..., None, None], R, 0.0)
        sv, vt = np.linalg.svd(R)[1:]
        ok &= fin & (sv[..., -1] > 1e-9 * sv[..., 0])
        if m == n:
            return ok
        Z = np.swapaxes(vt[..., m:, :], -1, -2)
        cols = [_hess_vec(cones, kind, surf, lam, [float(q == j) for j in range(n)])
                for q in range(n)]
        H = np.stack([np.stack(np.broadcast_arrays(*(v + 0.0 * x[0] for v in col)), -1)
                      for col in cols], -1)
        fin = np.isfinite(H).all(axis=(-2, -1))
        H = np.where(fin[..., None, None], H, 0.0)
        red = np.swapaxes(Z, -1, -2) @ (0.5 * (H + np.swapaxes(H, -1, -2))) @ Z
        big = np.maximum(1.0, np.abs(H).max(axis=(-2, -1)))
        ok &= fin & (np.linalg.eigvalsh(red)[..., 0] > tol * big)
    return ok


# ------------------------------------------------------------------------------------
# The grip problem: set-up, active-set guess, drivers
# ------------------------------------------------------------------------------------
def grip_problem(cones, kind, zero):
    """
    Build the :class:`ConicProblem` of ``min sum N`` (``kind='sum'``) or ``min max N``.

    ``zero`` is ``0.0`` or a zero array of the batch shape; rows for limits that are
    absent (``lo = 0``, ``hi = inf``) are made inert (``0 x + 1 >= 0``) in a batch and
    left out for one grasp.

    """
    n = 3 if kind == SUM else 4
    batch = not isinstance(zero, float)
    a, al, B, be = [], [], [], []
    for i in range(3):
        row = [zero] * n
        row[i] = zero + cones.w[i]
        a.append(row)
        al.append(zero)
        B.append([[zero + v for v in cones.G[i][r]] + [zero] * (n - 3) for r in range(2)])
        be.append([zero + cones.g[i][r] for r in range(2)])
    D, de = [], []
    for i in range(3):
        lo, hi = cones.lo[i], cones.hi[i]
        if batch:
            if np.any(lo > 0):
                row = [zero] * n
                row[i] = zero + 1.0
                D.append(row)
                de.append(zero - lo)
            fin = np.isfinite(hi)
            if np.any(fin):
                row = [zero] * n
                row[i] = np.where(fin, -1.0, 0.0)
                D.append(row)
                de.append(np.where(fin, hi, 1.0))
        else:
            if lo > 0.0:
                row = [0.0] * n
                row[i] = 1.0
                D.append(row)
                de.append(-lo)
            if hi < math.inf:
                row = [0.0] * n
                row[i] = -1.0
                D.append(row)
                de.append(hi)
    if kind == MAX:
        for i in range(3):
            row = [zero] * n
            row[i] = zero - 1.0
            row[3] = zero + 1.0
            D.append(row)
            de.append(zero)
    return ConicProblem(list(_C[kind]), a, al, B, be, D, de)


def start_point(cones, kind, ops):
    """Start where each finger holds its share alone: ``N_i = max(lo_i, |g_i| / w_i)``."""
    N = []
    for i in range(3):
        g0, g1 = cones.g[i]
        v = ops.maximum(cones.lo[i], ops.sqrt(g0 * g0 + g1 * g1) / cones.w[i])
        v = ops.minimum(v, cones.hi[i])
        N.append(v)
    if kind == MAX:
        N.append(ops.maximum(ops.maximum(N[0], N[1]), N[2]))
    return N


def _row_codes(cones, kind):
    """Which linear rows :func:`grip_problem` made, as (element, index) in order."""
    out = []
    for i in range(3):
        lo, hi = cones.lo[i], cones.hi[i]
        if isinstance(lo, float):
            if lo > 0.0:
                out.append((LOWER, i))
            if hi < math.inf:
                out.append((UPPER, i))
        else:
            if np.any(lo > 0):
                out.append((LOWER, i))
            if np.any(np.isfinite(hi)):
                out.append((UPPER, i))
    if kind == MAX:
        out += [(TOP, i) for i in range(3)]
    return out


#: KKT error at which the interior-point method hands over to the Newton polish (which
#: makes the answer exact: there is no need to push the interior point further).
IPM_TOL = 1e-8

#: Candidate elements, in the fixed order used to encode a pattern as a bit mask.
ELEMENTS = tuple((t, i) for t in (SURFACE, APEX, LOWER, UPPER, TOP) for i in range(3))
_BIT = {el: 1 << k for k, el in enumerate(ELEMENTS)}


def encode(pattern):
    """Bit mask of a pattern (see :data:`ELEMENTS`)."""
    return sum(_BIT[el] for el in pattern)


def decode(code):
    """Pattern of a bit mask."""
    return tuple(el for k, el in enumerate(ELEMENTS) if code >> k & 1)


def guess_pattern(cones, kind, prob, x, Z, Zl, Sl, ops):
    """
    Active set suggested by an interior-point solution, as bit masks.

    A cone is inactive where its multiplier is negligible next to its slack, at its
    apex where the slack is negligible next to the multiplier (only if ``lo_i = 0``), and
    on its surface otherwise. A linear row is active where its multiplier exceeds its
    slack. Returns the code (int, or int array).

    """
    code = 0 if not ops.batch else np.zeros(np.shape(x[0]), np.int64)
    xs = ops.abs(x[0])
    for j in range(1, len(x)):
        xs = ops.maximum(xs, ops.abs(x[j]))
    xs = ops.maximum(xs, 1.0)
    for i in range(3):
        s0 = _cone_val(prob, i, x)[0]
        z0 = Z[i][0]
        q = z0 / (ops.abs(s0) + ops.abs(z0) + 1e-300)
        # the apex needs the whole slack (N_i and f_i) negligible, not just small next to z
        tiny = ops.abs(s0) <= 1e-5 * xs
        apex = (q > 0.999) & tiny & (cones.lo[i] <= 0.0) if ops.batch else (
            q > 0.999 and tiny and cones.lo[i] <= 0.0)
        surf = (q >= 1e-3) & ~apex if ops.batch else (q >= 1e-3 and not apex)
        code = code + ops.where(surf, _BIT[(SURFACE, i)], 0) + ops.where(apex, _BIT[(APEX, i)], 0)
    for (el, r_) in zip(_row_codes(cones, kind), range(len(Zl))):
        act = Zl[r_] > Sl[r_]
        code = code + ops.where(act, _BIT[el], 0)
    if ops.batch:
        return code
    return int(code)


def _trim(pattern, n, lam=None):
    """Drop elements until the pattern has at most ``n`` rows; apex implies its bound."""
    pat = list(pattern)
    # an apex already fixes N_i = 0: a lower bound on the same finger is redundant
    for el in list(pat):
        if el[0] == APEX and (LOWER, el[1]) in pat:
            pat.remove((LOWER, el[1]))
    while pattern_rows(pat) > n:
        # prefer dropping bounds and top rows over cones
        for typ in (TOP, UPPER, LOWER, SURFACE, APEX):
            cand = [el for el in pat if el[0] == typ]
            if cand:
                pat.remove(cand[-1])
                break
    return tuple(pat)


def _update(pattern, violated, negative, n, fewest=None):
    """
    One primal active-set change: drop the negative multiplier, add the violation.

    Returns ``None`` unless the new pattern has between ``fewest`` (default ``n - 1``)
    and ``n`` rows.

    """
    pat = list(pattern)
    if negative is not None:
        el = pat.pop(negative)
        if el[0] == APEX:        # the finger is needed: its cone touches, off the apex
            pat.append((SURFACE, el[1]))
    if violated is not None:
        if violated[0] == SURFACE and (APEX, violated[1]) in pat:
            return None
        pat.append(violated)
    pat = _trim(pat, n)
    if not (n - 1 if fewest is None else fewest) <= pattern_rows(pat) <= n:
        return None
    return tuple(pat)


#: Try the active-set walk (:mod:`grasp_friction_node._walk`) before the interior point.
WALK = True


def _walk_sum(cones, start=None):
    """
    Cold ``min sum N`` by the walk (:func:`grasp_friction_node._walk.cold_sum`), certified.

    Returns ``(x, pattern, iterations)``, or ``None`` if the walk does not settle it.

    """
    g = [cones.g[i][a] for i in range(3) for a in range(2)]
    G = [cones.G[i][a][j] for i in range(3) for a in range(2) for j in range(3)]
    out = _walk.cold_sum(g, G, cones.w, cones.lo, cones.hi, start)
    if out is None:
        return None
    return out[0], tuple((SURFACE, i) for i in out[2]), out[3]


#: Newton iterations of a probe of the lean interior point (:data:`._ipm3.PROBE_AT`).
PROBE_NEWTON = 6


def solve_scalar(cones, kind, *, warm=None, polish=True, start=None, farkas=True,
                 walk=True):
    """
    One grasp: warm Newton if possible, else interior point plus Newton polish.

    Parameters
    ----------
    cones : Cones
        Float components.
    kind : {'sum', 'max'}
        The objective.
    warm : (pattern, x) or None
        Active set and point of a previous solution.
    polish : bool
        Polish the interior-point solution by Newton (else return it as is).
    start : list of floats, optional
        Starting point of the interior-point method.
    farkas : bool
        Trust the lean interior point's infeasibility certificate also with force limits
        (``None`` is returned at once). The callers decide feasibility again by the
        min-max ratio; only a set known to be thin (the second stage of ``max``) passes
        ``False``.
    walk : bool
        Try the active-set walk first (cold ``sum``); ``False`` where the caller has.

    Returns
    -------
    x : list of floats or None
        Solution (``None``: the interior-point method did not converge, the problem is
        probably infeasible).
    pattern : tuple or None
        Certified active set (``None`` if only the interior-point accuracy is reached).
    iterations : int
        Interior-point plus Newton iterations.

    """
    ops = SCALAR
    n = 3 if kind == SUM else 4
    its = 0
    if warm is not None:
        pattern, x = warm
        for _ in range(3):
            try:
                x1, lam, it, conv = newton(cones, kind, pattern, x, ops, max_iter=8)
                its += it
                ok, viol, neg = certify(cones, kind, pattern, x1, lam, ops)
                ok = ok and conv
            except (ZeroDivisionError, ValueError, OverflowError):
                break
            if ok:
                return x1, pattern, its
            pattern = _update(pattern, viol, neg, n)
            if pattern is None:
                break
            x = x1
    if kind == SUM and start is None and WALK and walk:
        out = _walk_sum(cones)
        if out is not None:
            x, pattern, it = out
            return x, pattern, its + it
    prob = grip_problem(cones, kind, 0.0)
    x0 = start_point(cones, kind, ops) if start is None else list(start)
    if kind == SUM and start is None:
        # the unrolled interior point (same iteration, ~3x cheaper in Python floats)
        lin = []
        for i in range(3):
            if cones.lo[i] > 0.0:
                lin.append((i, 1.0, -cones.lo[i]))
            if cones.hi[i] < math.inf:
                lin.append((i, -1.0, cones.hi[i]))
        gf = [cones.g[i][a] for i in range(3) for a in range(2)]
        Gf = [cones.G[i][a][j] for i in range(3) for a in range(2) for j in range(3)]
        found = []

        def probe(xk, zk, zlk, slk):
            # the active set that the iterates suggest, polished and certified (as below)
            pat = _trim(decode(guess_pattern(cones, kind, prob, xk, [zk[0:3], zk[3:6], zk[6:9]],
                                             zlk, slk, ops)), n)
            N1, _, it1 = fast_sum(gf, Gf, cones.w, cones.lo, cones.hi, pat, xk,
                                  max_iter=PROBE_NEWTON)
            found[:] = [N1, pat, (found[2] if found else 0) + it1]
            return N1 is not None

        x, z, _, Zl, Sl, st, it, err = _ipm3.solve(gf, Gf, cones.w, lin,
                                                   probe=probe if polish else None)
        if st == 2.0:
            return found[0], found[1], its + it + found[2]
        its += found[2] if found else 0
        Z = [z[0:3], z[3:6], z[6:9]]
        if st == -1.0 and (farkas or not lin):
            # a Farkas certificate: infeasible, no need to polish (with force limits the
            # set can be thin, a limit set to the optimum of another stage: no shortcut)
            return None, None, its + it
        if st != 1.0:
            # the lean iteration lost its way (rounding at the boundary): the full one
            x, Z, Zl, Sl, err, it2 = ipm_sum(gf, Gf, cones.w, lin)
            it += it2
    else:
        x, Z, Zl, Sl, err, it = ipm(prob, x0, ops, tol=IPM_TOL,
                                    max_iter=40 if start is None else 80)
    its += it
    if not err <= 1e-4:
        return None, None, its
    if not polish:
        return (x if err <= 1e-6 else None), None, its
    pattern = _trim(decode(guess_pattern(cones, kind, prob, x, Z, Zl, Sl, ops)), n)
    if kind == SUM:
        # the unrolled Newton and certificate first (the common patterns)
        gf = [cones.g[i][a] for i in range(3) for a in range(2)]
        Gf = [cones.G[i][a][j] for i in range(3) for a in range(2) for j in range(3)]
        N1, _, it = fast_sum(gf, Gf, cones.w, cones.lo, cones.hi, pattern, x[:3],
                             max_iter=20)
        its += it
        if N1 is not None:
            return N1, pattern, its
    xp = x
    for _ in range(3):
        if pattern_rows(pattern) not in (n, n - 1):
            break
        try:
            x1, lam, it, conv = newton(cones, kind, pattern, xp, ops)
            its += it
            ok, viol, neg = certify(cones, kind, pattern, x1, lam, ops)
            ok = ok and conv
        except (ZeroDivisionError, ValueError, OverflowError):
            break
        if ok:
            return x1, pattern, its
        pattern = _update(pattern, viol, neg, n)
        if pattern is None:
            break
        xp = x1
    if kind == SUM:
        # the walk from the interior point's answer (vertex, then each edge): it certifies
        # some optima that the guessed active set missed (the cold walk had started
        # elsewhere); a plain interior-point answer was 4e-7 off in the total there
        out = _walk_sum(cones, start=x[:3])
        if out is not None:
            return out[0], out[1], its + out[2]
    if err > 1e-10:
        # no certified active set (a degenerate optimum): the interior point alone, pushed
        # to full accuracy (the unrolled one for 'sum', whose iterations stay accurate
        # closer to the boundary than the lean one's)
        if kind == SUM and start is None:
            x2, _, _, _, err2, it = ipm_sum(gf, Gf, cones.w, lin, tol=1e-11, max_iter=60)
        else:
            x2, _, _, _, err2, it = ipm(prob, x0, ops, tol=1e-11, max_iter=60)
        its += it
        if err2 < err:
            x, err = x2, err2
    return (x if err <= 1e-6 else None), None, its


# ------------------------------------------------------------------------------------
# The min-max friction ratio (best effort, required friction)
# ------------------------------------------------------------------------------------
#: Forces beyond a tenth of this (scaled units, the load's friction is of order one) count
#: as an unbounded squeeze: a minimiser of the min-max ratio out there means its infimum
#: is approached only as the forces grow without bound (no finite best effort).
CAP = 1e6


def _simplex_coords(y, ops):
    """
    ``y_i = c0_i x_0 + c1_i x_1 + k_i`` with the largest ``y_e = 1 - x_0 - x_1`` eliminated.

    Returns the coefficients ``(c0, c1, k)`` (lists of 3 components) and the start
    ``(x_0, x_1)``. Eliminating the largest coordinate keeps the small ones exact: a finger
    whose force stays finite while the others grow without bound has ``y_i ~ s -> 0``.

    """
    big = ops.maximum(ops.maximum(y[0], y[1]), y[2])
    e0 = y[0] >= big
    e1 = (y[1] >= big) & ~e0 if ops.batch else (y[1] >= big and not e0)
    e = [e0, e1, (~(e0 | e1)) if ops.batch else not (e0 or e1)]
    f = (lambda c: np.where(c, 1.0, 0.0)) if ops.batch else (lambda c: 1.0 if c else 0.0)
    E = [f(v) for v in e]
    # x_0 = y_a, x_1 = y_b with (e, a, b) a rotation of (0, 1, 2)
    A = [E[2], E[0], E[1]]
    Bm = [E[1], E[2], E[0]]
    c0 = [A[i] - E[i] for i in range(3)]
    c1 = [Bm[i] - E[i] for i in range(3)]
    x0 = A[0] * y[0] + A[1] * y[1] + A[2] * y[2]
    x1 = Bm[0] * y[0] + Bm[1] * y[1] + Bm[2] * y[2]
    return (c0, c1, E), (x0, x1)


def _ratio_problem(cones, rho, d, zero, ops, coords, s_ref=1.0, r_ref=1.0):
    """
    Phase-one problem of the ratio iteration in ``x = (x_0, x_1, sigma, tau)``.

    The forces are ``N = y / s`` with ``y`` on the simplex (two free coordinates, see
    :func:`_simplex_coords`) and ``s = 1 / sum(N) >= 0``: every ratio is homogeneous of
    degree zero, so

        min t   s.t.  |s g_i + G_i y| <= rho w_i y_i + t d_i,
                      s lo_i <= y_i,  y_i <= s hi_i (finite hi_i), s >= 0.

    ``y`` is compact, and ``s = 0`` is the limit of an unbounded squeeze, where the ratios
    are those of the internal forces alone: no cap is needed, and an infimum approached
    only as the forces grow is found exactly (at ``s = 0``). ``s = s_ref sigma`` and
    ``t = r_ref tau`` with every cone divided by ``r_ref``: with ``s_ref = max(s, 1)`` and
    ``r_ref = max(rho, 1)`` the data stay of order one where the forces are small against
    the load (``s`` large) and the ratio is large.

    """
    c0, c1, k = coords
    ir = 1.0 / r_ref
    a, al, B, be = [], [], [], []
    for i in range(3):
        rw = rho * cones.w[i] * ir
        a.append([rw * c0[i] + zero, rw * c1[i] + zero, zero, zero + d[i]])
        al.append(rw * k[i] + zero)
        rows, consts = [], []
        for r in range(2):
            G = cones.G[i][r]
            rows.append([(G[0] * c0[0] + G[1] * c0[1] + G[2] * c0[2]) * ir + zero,
                         (G[0] * c1[0] + G[1] * c1[1] + G[2] * c1[2]) * ir + zero,
                         cones.g[i][r] * s_ref * ir + zero, zero])
            consts.append((G[0] * k[0] + G[1] * k[1] + G[2] * k[2]) * ir + zero)
        B.append(rows)
        be.append(consts)
    D, de = [], []
    for i in range(3):
        D.append([c0[i] + zero, c1[i] + zero, zero - cones.lo[i] * s_ref, zero])
        de.append(k[i] + zero)
        # y_i <= s hi_i, or s >= 0 where there is no upper limit
        hi = cones.hi[i]
        fin = ops.isfinite(hi)
        v = ops.where(fin, 1.0, 0.0)
        D.append([-v * c0[i] + zero, -v * c1[i] + zero, ops.where(fin, hi * s_ref, 1.0) + zero,
                  zero])
        de.append(-v * k[i] + zero)
    return ConicProblem([0.0, 0.0, 0.0, 1.0], a, al, B, be, D, de)


def ratios_ys(cones, y, s, ops):
    """``|s g_i + G_i y| / (w_i y_i)``: the ratios at ``N = y / s``, also at ``s = 0``."""
    c = Cones([[s * v for v in gi] for gi in cones.g], cones.G, cones.w, cones.lo, cones.hi)
    return ratios(c, y, ops)


def ops_min(a, b):
    """``min(a, b)`` for a float or an array ``a``."""
    return np.minimum(a, b) if isinstance(a, np.ndarray) else min(a, b)


def ratios(cones, N, ops):
    """``|f_i(N)| / (w_i N_i)`` (0 where ``f_i = 0``, inf where only ``N_i = 0``)."""
    f = cones.friction(N)
    out = []
    for i in range(3):
        r = ops.sqrt(f[i][0] * f[i][0] + f[i][1] * f[i][1])
        den = cones.w[i] * N[i]
        if ops.batch:
            with np.errstate(all='ignore'):
                q = np.where(r > 0, r / den, 0.0)
            q = np.where((r > 0) & ~(den > 0), np.inf, q)
        else:
            q = (r / den if den > 0.0 else math.inf) if r > 0.0 else 0.0
        out.append(q)
    return out


#: The first Dinkelbach sub-problems (one grasp) are solved only this accurately: they
#: serve to find the active set, which the Newton polish then makes exact.
ROUGH_TOL, ROUGH_STEPS = 1e-6, 3
#: The same for a batch: four sub-problems to 1e-3 (a batched step waits for its slowest
#: member, and a rough step takes about half the iterations of an accurate one).
BATCH_ROUGH_TOL, BATCH_ROUGH_STEPS = 1e-3, 4


#: A batch member's ratio iterate is polished once a step gains less than this (relative):
#: the iteration converges superlinearly, so Newton's start is then close.
POLISH_GAIN = 1e-2
#: Least share ``lam_k w_k N_k`` of an active cone in a polished finite ratio certificate,
#: and least ``sigma`` relative to ``sum_k |lam_k| |g_k|`` at ``s = 0``.
MIN_SHARE = 1e-7
#: The ratio patterns of surfaces only (the limits inactive), tried by the batched polish.
SURFACE_PATTERNS = tuple(tuple((SURFACE, i) for i in S)
                         for S in ((0, 1, 2), (0, 1), (0, 2), (1, 2)))
#: Interior-point iterations of a batched ratio step.
BATCH_RATIO_ITER = 15
#: The ratio iteration stops after a step that gains less than this (relative). It
#: converges superlinearly (each gain about 100 times the square of the last), so what
#: is left after such a step is far below it.
RATIO_GAIN = 1e-9
#: The same in a batch, for a member at an unbounded squeeze with a worst ratio far from 1.
UNBOUNDED_GAIN = 1e-7
#: Newton iterations of the ratio problem's warm start (near-degenerate optima converge
#: slowly: a finger with a tiny multiplier).
WARM_RATIO_ITER = 20


#: The cold walk of the ratio problem (one grasp, :func:`ratio_walk`): Newton steps per
#: active set, Newton steps in all, the largest step (relative to ``max(1, |N|)`` for the
#: forces and to ``rho``), the fraction of each force a step keeps, and how often a step
#: that makes the worst ratio grow is halved.
WALK_ITER, WALK_BUDGET, WALK_CAP, WALK_KEEP, WALK_HALVINGS = 20, 60, 0.5, 0.2, 6
#: A step shorter than this (relative to ``max(1, |N|)``) is not halved.
WALK_LOCAL = 3e-2
_SURF3 = ((SURFACE, 0), (SURFACE, 1), (SURFACE, 2))
_E_RHO = (0.0, 0.0, 0.0, 1.0)


def _cone_lists(cones):
    """``(g, G, w)`` of one grasp's cones as flat float lists (``G`` at ``6 i + 3 a + j``)."""
    return ([v for gi in cones.g for v in gi], [v for Gi in cones.G for Ga in Gi for v in Ga],
            list(cones.w))


def _worst(d, N):
    """Return the worst ratio ``max_i |f_i(N)| / (w_i N_i)`` (floats, ``N > 0``)."""
    g, G, w = d
    n0, n1, n2 = N[0], N[1], N[2]
    out = 0.0
    for i in range(3):
        b = 6 * i
        f0 = g[2 * i] + G[b] * n0 + G[b + 1] * n1 + G[b + 2] * n2
        f1 = g[2 * i + 1] + G[b + 3] * n0 + G[b + 4] * n1 + G[b + 5] * n2
        q = math.sqrt(f0 * f0 + f1 * f1) / (w[i] * N[i])
        if q > out:
            out = q
    return out


def _walk_rows(d, x, pattern, lo, hi):
    """
    Rows, residuals and surface data of ``pattern`` at ``x`` (floats, as :func:`_evaluate`).

    A surface ``i`` gives ``(G_i^T u_i - rho w_i e_i; -w_i N_i)`` and ``|f_i| - rho w_i N_i``;
    a force limit ``-e_i`` or ``+e_i``. ``fingers`` holds ``(row, i, qG_i, |f_i|)`` of the
    surfaces (the Hessian of ``|f_i|`` is ``qG qG^T / |f_i|``).
    """
    g, G, w = d
    rho = x[3]
    rows, res, fingers = [], [], []
    for typ, i in pattern:
        if typ != SURFACE:
            a = [0.0, 0.0, 0.0, 0.0]
            if typ == LOWER:
                a[i] = -1.0
                res.append(lo[i] - x[i])
            else:
                a[i] = 1.0
                res.append(x[i] - hi[i])
            rows.append(a)
            continue
        b = 6 * i
        A0, A1, A2, A3, A4, A5 = G[b:b + 6]
        f0 = g[2 * i] + A0 * x[0] + A1 * x[1] + A2 * x[2]
        f1 = g[2 * i + 1] + A3 * x[0] + A4 * x[1] + A5 * x[2]
        r = math.sqrt(f0 * f0 + f1 * f1)
        u0, u1 = f0 / r, f1 / r
        a = [A0 * u0 + A3 * u1, A1 * u0 + A4 * u1, A2 * u0 + A5 * u1, -w[i] * x[i]]
        a[i] -= rho * w[i]
        rows.append(a)
        res.append(r - rho * w[i] * x[i])
        fingers.append((len(rows) - 1, i, A3 * u0 - A0 * u1, A4 * u0 - A1 * u1,
                        A5 * u0 - A2 * u1, r))
    return rows, res, fingers


def _solve4(M, b):
    """Solve the 4x4 system ``M y = b`` (lists; Gaussian elimination, partial pivoting)."""
    A = [list(M[k]) + [b[k]] for k in range(4)]
    for c in range(4):
        piv = max(range(c, 4), key=lambda k: abs(A[k][c]))
        A[c], A[piv] = A[piv], A[c]
        p = A[c][c]
        if p == 0.0:
            raise ZeroDivisionError('singular vertex')
        for k in range(c + 1, 4):
            f = A[k][c] / p
            if f != 0.0:
                Ak, Ac = A[k], A[c]
                for j in range(c + 1, 5):
                    Ak[j] -= f * Ac[j]
    y = [0.0, 0.0, 0.0, 0.0]
    for c in (3, 2, 1, 0):
        Ac = A[c]
        y[c] = (Ac[4] - sum(Ac[j] * y[j] for j in range(c + 1, 4))) / Ac[c]
    return y


def _vertex_step(d, x, pattern, lo, hi):
    """Newton step of :func:`ratio_walk` on four active rows: ``(dx, lam)`` (floats)."""
    rows, res = _walk_rows(d, x, pattern, lo, hi)[:2]
    dx = _solve4(rows, [-v for v in res])
    # multipliers: R^T lam = -c
    RT = [[rows[k][j] for k in range(4)] for j in range(4)]
    return dx, _solve4(RT, [0.0, 0.0, 0.0, -1.0])


def _curve_step(d, x, lam, pattern=_SURF3, lo=None, hi=None):
    """
    Newton step of :func:`ratio_walk` on three active rows (floats, unrolled).

    ``pattern``: three cone surfaces (the curve where the three ratios are equal) or a mix
    of surfaces and force limits (``lo``, ``hi``). Back to the curve (least norm), then
    Newton along it on the Lagrangian; where that is concave (far from the lowest point),
    on its convex part (``|lam|``), as the sum problem's walk does on an edge, and downhill
    by a fixed length where it has no curvature at all. The same step as :func:`newton` on
    that pattern. Returns ``(dx, lam+)``, the multipliers in the order of ``pattern``.
    """
    w = d[2]
    rows, res, fingers = _walk_rows(d, x, pattern, lo, hi)
    (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3) = rows
    # the Gram matrix of the rows and its inverse (cofactors)
    maa = a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3
    mab = a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3
    mac = a0 * c0 + a1 * c1 + a2 * c2 + a3 * c3
    mbb = b0 * b0 + b1 * b1 + b2 * b2 + b3 * b3
    mbc = b0 * c0 + b1 * c1 + b2 * c2 + b3 * c3
    mcc = c0 * c0 + c1 * c1 + c2 * c2 + c3 * c3
    kaa, kab, kac = mbb * mcc - mbc * mbc, mac * mbc - mab * mcc, mab * mbc - mac * mbb
    kbb, kbc, kcc = maa * mcc - mac * mac, mab * mac - maa * mbc, maa * mbb - mab * mab
    idet = 1.0 / (maa * kaa + mab * kab + mac * kac)

    def gram(va, vb, vc):
        return ((kaa * va + kab * vb + kac * vc) * idet, (kab * va + kbb * vb + kbc * vc) * idet,
                (kac * va + kbc * vb + kcc * vc) * idet)
    ya, yb, yc = gram(-res[0], -res[1], -res[2])
    p = [a0 * ya + b0 * yb + c0 * yc, a1 * ya + b1 * yb + c1 * yc,
         a2 * ya + b2 * yb + c2 * yc, a3 * ya + b3 * yb + c3 * yc]
    if lam is None:
        lam = [-v for v in gram(a3, b3, c3)]
    # null direction of the rows (generalised cross product)
    d01 = a0 * b1 - a1 * b0
    d02 = a0 * b2 - a2 * b0
    d03 = a0 * b3 - a3 * b0
    d12 = a1 * b2 - a2 * b1
    d13 = a1 * b3 - a3 * b1
    d23 = a2 * b3 - a3 * b2
    z = [c1 * d23 - c2 * d13 + c3 * d12, -(c0 * d23 - c2 * d03 + c3 * d02),
         c0 * d13 - c1 * d03 + c3 * d01, -(c0 * d12 - c1 * d02 + c2 * d01)]

    def hess(lm, v):
        out = [0.0, 0.0, 0.0, 0.0]
        v3 = v[3]
        for k, i, q0, q1, q2, r in fingers:
            t = lm[k] * (q0 * v[0] + q1 * v[1] + q2 * v[2]) / r
            out[0] += t * q0
            out[1] += t * q1
            out[2] += t * q2
            lw = lm[k] * w[i]
            out[i] -= lw * v3
            out[3] -= lw * v[i]
        return out
    Hz = hess(lam, z)
    zHz = z[0] * Hz[0] + z[1] * Hz[1] + z[2] * Hz[2] + z[3] * Hz[3]
    if not zHz > 0.0:
        lam = [abs(v) for v in lam]
        Hz = hess(lam, z)
        zHz = z[0] * Hz[0] + z[1] * Hz[1] + z[2] * Hz[2] + z[3] * Hz[3]
    Hp = hess(lam, p)
    slope = z[3] + z[0] * Hp[0] + z[1] * Hp[1] + z[2] * Hp[2] + z[3] * Hp[3]
    if zHz > 0.0:
        alpha = -slope / zHz
    else:
        # no curvature to go by: downhill along the curve, as far as the cap lets
        alpha = -math.copysign(1e3 * max(1.0, abs(x[0]), abs(x[1]), abs(x[2]))
                               / math.sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]), slope)
    dx = [p[j] + alpha * z[j] for j in range(4)]
    e0, e1, e2 = Hp[0] + alpha * Hz[0], Hp[1] + alpha * Hz[1], Hp[2] + alpha * Hz[2]
    e3 = 1.0 + Hp[3] + alpha * Hz[3]
    lp = gram(a0 * e0 + a1 * e1 + a2 * e2 + a3 * e3, b0 * e0 + b1 * e1 + b2 * e2 + b3 * e3,
              c0 * e0 + c1 * e1 + c2 * e2 + c3 * e3)
    return dx, [-lp[0], -lp[1], -lp[2]]


def _walk_step(cones, d, pattern, x, lam):
    """Undamped step of :func:`ratio_walk` on ``pattern``: ``(dx, lam+)``."""
    if len(pattern) == 3:
        return _curve_step(d, x, lam, pattern, cones.lo, cones.hi)
    if len(pattern) == 4:
        return _vertex_step(d, x, pattern, cones.lo, cones.hi)
    f = cones.friction(x)
    rows, res, surf = _evaluate(cones, RATIO, pattern, x, f, SCALAR)
    if lam is None:
        lam = _multipliers(rows, _E_RHO, SCALAR)
    return _kkt_step(cones, RATIO, rows, res, surf, lam, _E_RHO)


def ratio_walk(cones, N0, budget):
    """
    Cold start of the ratio problem (floats): a damped Newton walk from ``N0``, certified.

    Most minimisers of the worst ratio have all three cones at it (the lowest point of the
    curve where the three ratios are equal) or two (the lowest point of a surface), maybe
    with a force at a limit. The walk starts on the three cones. Its steps are capped
    (:data:`WALK_CAP`), keep the forces positive (:data:`WALK_KEEP`), stop at a force limit
    (which joins the active set) and are halved while the worst of the three ratios grows.
    Where it settles, the KKT certificate (:func:`certify`) decides; if it fails, one
    primal active-set change (:func:`_update`: drop the most negative multiplier, add the
    worst violation) and on. Forces past ``CAP / 10`` fail (an infimum at an unbounded
    squeeze: the Dinkelbach iteration finds it).

    Returns ``(pattern, x, iterations)``, ``pattern`` None where it fails; ``budget`` caps
    the Newton steps.
    """
    if not (min(N0) > 0.0 and max(N0) < 0.1 * CAP):
        return None, None, 0
    d = _cone_lists(cones)
    lo, hi = cones.lo, cones.hi
    # inside the box (a start on a limit, as t 1 often is, would meet it at once)
    N0 = [min(max(v, lo[i] * 1.05), hi[i] * 0.95) if lo[i] * 1.05 < hi[i] * 0.95
          else 0.5 * (lo[i] + hi[i]) for i, v in enumerate(N0)]
    x = N0 + [_worst(d, N0)]
    pattern = _SURF3
    its = 0
    dropped, swapped = None, False
    try:
        for _ in range(4):
            lam = None
            for _ in range(WALK_ITER):
                if its >= budget:
                    return None, None, its
                its += 1
                dx, lam = _walk_step(cones, d, pattern, x, lam)
                if not math.isfinite(dx[0] + dx[1] + dx[2] + dx[3]):
                    return None, None, its
                N = x[:3]
                size = max(1.0, abs(N[0]), abs(N[1]), abs(N[2]))
                dm = max(abs(dx[0]), abs(dx[1]), abs(dx[2]))
                sc = 1.0
                if dm > WALK_CAP * size:
                    sc = WALK_CAP * size / dm
                if abs(dx[3]) * sc > WALK_CAP * x[3]:
                    sc = WALK_CAP * x[3] / abs(dx[3])
                for j in range(3):
                    if N[j] + sc * dx[j] < WALK_KEEP * N[j]:
                        sc = (1.0 - WALK_KEEP) * N[j] / -dx[j]
                worst = _worst(d, N)
                # (short steps go in full: the worst ratio is not a merit function near the
                # curve, where it blocks Newton's steps by a hair (the Maratos effect))
                for _ in range(WALK_HALVINGS if sc * dm > WALK_LOCAL * size else 0):
                    Nn = [N[j] + sc * dx[j] for j in range(3)]
                    if _worst(d, Nn) <= worst * (1.0 + 1e-9) or sc * dm <= 1e-10 * size:
                        break
                    sc *= 0.5
                # a force limit in the way: stop there, and it joins the active set
                hit = None
                for j in range(3):
                    v = N[j] + sc * dx[j]
                    if v > hi[j] and (UPPER, j) not in pattern:
                        sc, hit = (hi[j] - N[j]) / dx[j], (UPPER, j)
                    elif v < lo[j] and lo[j] > 0.0 and (LOWER, j) not in pattern:
                        sc, hit = (lo[j] - N[j]) / dx[j], (LOWER, j)
                x = [x[j] + sc * dx[j] for j in range(4)]
                if not max(x[:3]) < 0.1 * CAP:
                    return None, None, its
                if hit is not None:
                    x[hit[1]] = hi[hit[1]] if hit[0] == UPPER else lo[hit[1]]
                    if hit == dropped:
                        # the limit its multiplier let go is back in the way (the lowest
                        # point of the others lies beyond it): it stays, and the cone with
                        # the least multiplier leaves instead, once; a second cycle ends
                        # the walk (the iteration decides)
                        if swapped or len(pattern) < 3:
                            return None, None, its
                        swapped = True
                    if hit == dropped or len(pattern) == 4:
                        # (at a vertex the limit takes that cone's place too)
                        k = min((k for k in range(len(pattern)) if pattern[k][0] == SURFACE),
                                key=lam.__getitem__)
                        pattern = pattern[:k] + pattern[k + 1:]
                    pattern, lam = pattern + (hit,), None
                    continue
                if sc == 1.0 and dm <= 1e-13 * size and abs(dx[3]) <= 1e-13 * x[3]:
                    break
            f = cones.friction(x)
            rows = _evaluate(cones, RATIO, pattern, x, f, SCALAR)[0]
            ok, viol, neg = certify(cones, RATIO, pattern, x,
                                    _multipliers(rows, _E_RHO, SCALAR), SCALAR)
            if ok:
                return pattern, x, its
            dropped = pattern[neg] if neg is not None else None
            pattern = _update(pattern, viol, neg, 4, 2)
            if pattern is None:
                break
            if sorted(pattern) == list(_SURF3):
                pattern = _SURF3            # (the unrolled step)
    except (ZeroDivisionError, ValueError, OverflowError, np.linalg.LinAlgError):
        pass
    return None, None, its


def _near_homogeneous(cones):
    """
    Whether the load's friction is below ``1e-3`` of the lower force limits (floats).

    Then the ratios barely change when all forces are scaled: the least-bad forces form
    (nearly) a ray, and a walk may slide along it to the upper limits, where the tie-break
    cannot pull it back (the least-bad set has no interior). The iteration is kept there.
    """
    g = max(math.hypot(cones.g[i][0], cones.g[i][1]) for i in range(3))
    return g < 1e-3 * max(cones.lo)


def _walk_cold(cones, near):
    """:func:`ratio_walk` from ``near`` (if any), ``t 1`` and the start point in turn."""
    starts = [] if near is None else [list(near[:3])]
    t = min_max_ratio_1d(cones, SCALAR)[1]
    if 0.0 < t < math.inf:
        starts.append([t, t, t])
    starts.append(start_point(cones, SUM, SCALAR))
    its = 0
    for N0 in starts:
        pat, x, it = ratio_walk(cones, N0, WALK_BUDGET - its)
        its += it
        if pat is not None and _plausible(cones, x, N0):
            return pat, x, its
    return None, None, its


def min_max_ratio(cones, ops, *, warm=None, start=None, ys=False, max_outer=60,
                  polish=True, alt=None, guess=None):
    """
    ``rho* = min over N in [lo, hi] of max_i |f_i(N)| / (w_i N_i)``.

    Parameters
    ----------
    cones : Cones
        ``w`` are the weights (friction coefficients ``mu_i``, or ones).
    ops : _Ops
        :data:`SCALAR` or :data:`BATCH`.
    warm : (pattern, x) or None
        Active set and ``x = (N, rho)`` of a previous solution (scalar mode).
    start : (y, s) or None
        Start of the iteration in its own variables (see Notes); in a batch, members
        whose start is not finite with ``s > 0`` take the default one.
    ys : bool
        Also return the last ``(y, s)``.
    max_outer : int
        Dinkelbach iterations.
    polish : bool
        (Batch) polish members near the end of their iteration by Newton's method
        (:func:`_polish_members`); certified members stop there. (Scalar mode) walk to
        the minimiser first where no warm start settles it (:func:`ratio_walk`).
    guess : list of 3 floats or None
        (Scalar mode) forces near the minimiser, without an active set (the main
        problem's answer, say): the walk's first start and, if better, the iteration's.
    alt : (pattern, x) or None
        (Scalar mode) a second warm start, tried where ``warm`` fails: an earlier solution
        with another active set (the least-bad point can jump between two minimisers).

    Returns
    -------
    rho : component
    N : list of 3 components
        A minimiser.
    finite : bool or bool array
        ``False`` where a force with no upper limit is beyond ``CAP / 10`` at the minimiser
        (``N`` is inf there): the infimum is approached as the squeeze grows without bound.
        ``rho`` is exact then too: it is found at ``s = 0`` (see below).
    pattern : tuple or None, or int array
        Certified active set of ``x = (N, rho)``, for a warm start, or ``(ZERO, faces,
        y)`` where the infimum is certified at an unbounded squeeze (:func:`zero_certificate`;
        ``N`` is inf there, ``y`` the direction; ``faces`` is None where it is not certified,
        a hint for the next warm start); in a batch, the codes
        (:func:`encode`) of the members settled at a finite point by the polish, -1 for
        the others (not certified, or at an unbounded squeeze).
    iterations : int or int array

    Notes
    -----
    The problem is quasi-convex. Generalised Dinkelbach iteration (Crouzeix, Ferland and
    Schaible, 1985): with ``rho_k`` the worst ratio at the current point, the convex
    phase-one problem :func:`_ratio_problem` has a negative optimum iff a better point
    exists, and the worst ratio at its solution is ``rho_{k+1} < rho_k``. It runs in
    ``N = y / s`` with ``y`` on the simplex and ``s = 1 / sum(N)``: the ratios are
    homogeneous of degree zero in ``(y, s)``, the domain is compact, and an unbounded
    squeeze is the point ``s = 0``, so no step can run off towards infinity and the
    infimum at infinity is found exactly. The slack terms are scaled by the current
    denominators (superlinear convergence), floored so that an idle finger does not hold
    the others back; after a step without gain, one plain (uniformly scaled) step is
    tried. The result is polished by :func:`newton` on the KKT system in ``x = (N, rho)``; a KKT
    point is the global minimum: with multipliers ``lam >= 0`` (not all zero since
    ``sum lam_i w_i N_i = 1``), ``N*`` minimises the convex
    ``sum lam_i (|f_i| - rho* w_i N_i)`` over the box, which is zero at ``N*`` and would be
    negative at any point with all ratios below ``rho*``.

    """
    batch = ops.batch
    its = 0 if not batch else np.zeros(np.shape(cones.w[0] + 0.0 * cones.g[0][0]), int)
    if (warm is not None and not batch and warm[0] and warm[0][0] == ZERO
            and any(h < math.inf for h in cones.hi)):
        # a token of another problem: at s = 0 a finger with an upper limit has y_i = 0
        # (s lo_i <= y_i <= s hi_i), so a squeeze that moves it is not in this problem's
        # domain (with every force limited, no squeeze is unbounded at all); and where it
        # has y_i = 0 (the closed form's apex), the iteration started there stayed at s = 0,
        # NaN forces where the cold solve finds finite ones: the hint is for unlimited
        # problems only
        warm = None
    if warm is not None and not batch and warm[0] and warm[0][0] == ZERO:
        # the previous load's infimum at an unbounded squeeze: that problem does not
        # depend on the load, only its certificate's sign does
        out = _unbounded_closed(cones, its, ys)
        if out is not None:
            return out
        if warm[0][1] is not None:
            out = zero_certificate(cones, warm[0][2], math.inf, warm[0][1])
        if out is None:         # (a multiplier near zero: another set from there)
            out = zero_certificate(cones, warm[0][2], math.inf)
        if out is not None:
            return _zero_out(out, 1, ys)
        if start is None:
            # not certified (a finger whose force stays finite, a degenerate optimum): the
            # iteration goes on from there, a few steps instead of a cold start's 5-11
            start = (list(warm[0][2]), 0.0)
        warm = None
    if warm is not None and not batch:
        pattern, x = warm
        x_warm = x
        # Newton on the previous active set; on failure, up to three primal active-set
        # updates (drop the most negative multiplier, add the worst violation), as the
        # main problem's warm start does: a moving load changes which fingers are pinned
        pat, x1, it = active_newton(cones, RATIO, pattern, x, 4, WARM_RATIO_ITER, fewest=1)
        its += it
        if pat is not None and _plausible(cones, x1, x_warm):
            return _ratio_out(x1[3], x1[:3], True, pat, its, ys)
        if alt is not None and alt[0] and alt[0][0] != ZERO and alt[0] != pattern:
            pat, x1, it = active_newton(cones, RATIO, alt[0], alt[1], 2, WARM_RATIO_ITER,
                                        fewest=1)
            its += it
            if pat is not None and _plausible(cones, x1, x_warm):
                return _ratio_out(x1[3], x1[:3], True, pat, its, ys)
    # a point near the minimiser: the warm one, else the guess
    near = None
    if not batch:
        near = x_warm if warm is not None else (None if guess is None else list(guess))
    if not batch and start is None and polish and not _near_homogeneous(cones):
        # cold (or the warm sets failed): the walk settles most problems in ~20 Newton
        # steps; the iteration below takes the rest
        pat, x1, it = _walk_cold(cones, near)
        its += it
        if pat is not None:
            return _ratio_out(x1[3], x1[:3], True, pat, its, ys)
    if not batch and warm is None:
        out = _unbounded_closed(cones, its, ys)
        if out is not None:
            return out
    zero = 0.0 * (cones.g[0][0] + cones.w[0])
    if start is not None and not batch:
        y, s = list(start[0]), start[1]
    else:
        N = start_point(cones, SUM, ops)
        N = [ops.minimum(ops.maximum(v, ops.minimum(1e-3 + zero, hi)), hi)
             for v, hi in zip(N, cones.hi)]
        if batch:
            N = _ray_start(cones, N)
        if near is not None:
            # the previous solution, where its worst ratio is better than the cold start's
            Nw = [min(max(v, cones.lo[i]), cones.hi[i]) for i, v in enumerate(near[:3])]
            if max(ratios(cones, Nw, ops)) < max(ratios(cones, N, ops)) and min(Nw) > 0.0:
                N = Nw
        tot = N[0] + N[1] + N[2]
        y = [v / tot for v in N]
        s = 1.0 / tot + zero
        if start is not None:       # batch: members with a start (finite, s > 0) take it
            use = np.isfinite(start[1]) & (start[1] > 0.0)
            for i in range(3):
                use &= np.isfinite(start[0][i])
            y = [np.where(use, a, b) for a, b in zip(start[0], y)]
            s = np.where(use, start[1], s)
    q = ratios_ys(cones, y, s, ops)
    rho = ops.maximum(ops.maximum(q[0], q[1]), q[2])
    rho = ops.where(rho < 1e30, rho, 1e30)
    if batch:
        y = [np.array(v, dtype=float) for v in y]
        s = np.array(s, dtype=float)
        rho = np.array(rho, dtype=float)
        its = np.array(its)
        finished = np.zeros(np.shape(zero), bool)
        plain = np.zeros(np.shape(zero), bool)
        # members settled by the batched polish: their exact point and active set
        Xc = [np.full(np.shape(zero), np.nan) for _ in range(4)]
        codes = np.full(np.shape(zero), -1, np.int64)
        tried = np.zeros(np.shape(zero), bool)
        # an infimum at an unbounded squeeze in closed form: no iteration at all
        closed, rz, yz = _plane.unbounded_infimum(cones, ops)
        if closed.any():
            for i in range(3):
                y[i] = np.where(closed, yz[i], y[i])
            s = np.where(closed, 0.0, s)
            rho = np.where(closed, rz, rho)
            finished |= closed
    rough_steps = ROUGH_STEPS
    for outer in range(max_outer):
        if batch:
            # only the members still improving are iterated
            act = np.nonzero(~finished)[0]
            if act.size <= SCALAR_TAIL:
                # a few slow members (a degenerate optimum) would hold the batch at a
                # fixed ~1 ms per iteration: they go on one by one, from where they are
                _finish_members(cones, act, y, s, rho, its, Xc, codes)
                break
            sub = cones_subset(cones, act)
            tol = BATCH_ROUGH_TOL if outer < BATCH_ROUGH_STEPS else 1e-11
            yn, sn, rnew, it = _dinkelbach_step(sub, [v[act] for v in y], s[act], rho[act],
                                                ops, tol, plain[act])[:4]
            its[act] += it
            better = (rnew < rho[act]) & np.isfinite(rnew)
            for j in range(3):
                y[j][act] = np.where(better, yn[j], y[j][act])
            s[act] = np.where(better, sn, s[act])
            gain = np.where(better, rho[act] - rnew, 0.0)
            rho[act] = np.where(better, rnew, rho[act])
            # no gain: a plain step next (as for one grasp), then stop. At an unbounded
            # squeeze (no finite command: only the infimum is used) whose ratio is far
            # from one (no status at stake) a gain of UNBOUNDED_GAIN will do: a finger
            # near its apex there lets the iteration creep, ~1e-8 per step, uncertified
            rel = np.where(_unbounded(sub, [v[act] for v in y], s[act], ops)
                           & (np.abs(rho[act] - 1.0) > 1e-3), UNBOUNDED_GAIN, RATIO_GAIN)
            weak = ~(gain > rel * np.maximum(rho[act], 1e-12)) & (outer >= BATCH_ROUGH_STEPS)
            finished[act] = weak & plain[act]
            plain[act] = weak & ~plain[act]
            if polish:
                # as for one grasp, a certified Newton polish ends a member's iteration; only
                # near the end (a small gain: the iteration converges superlinearly), where
                # Newton's start is close enough; every pattern the first time
                near = better & (gain < POLISH_GAIN * rho[act])
                # and a point that has just reached an unbounded squeeze (s = 0)
                unb = _unbounded(cones, y, s, ops)[act]
                near |= unb & ~tried[act]
                near = act[near]
                first = near[~tried[near]]
                tried[first] = True
                _polish_members(cones, first, y, s, rho, finished, Xc, codes, full=True)
                again = near[~np.isin(near, first)]     # (the others were just tried)
                _polish_members(cones, again, y, s, rho, finished, Xc, codes, full=False)
            if finished.all():
                break
        else:
            rough = outer < rough_steps
            yn, sn, rnew, it, state = _dinkelbach_step(cones, y, s, rho, ops,
                                                       ROUGH_TOL if rough else 1e-11)
            its += it
            if not rough and not rnew < rho * (1.0 - RATIO_GAIN):
                # a plain step (slacks not scaled by the denominators) before giving up:
                # a finger whose friction and normal force vanish together holds the
                # scaled step back
                step = _dinkelbach_step(cones, y, s, rho, ops, plain=True)
                its += step[3]
                if step[2] < rnew:
                    yn, sn, rnew, _, state = step
            gain = rho - rnew if rnew < rho else 0.0
            if rough and not gain > 0.0:
                rough_steps = 0             # the same sub-problem, accurately next
            if gain > 0.0:
                y, s, rho = yn, sn, rnew
                # the active set is usually clear long before the ratio converges: a
                # certified Newton polish ends the iteration (a KKT point is the minimum)
                if not _unbounded(cones, y, s, ops):
                    N = [v / s for v in y]
                    pattern, xr = _polish_ratio(cones, N, rho, state)
                    if pattern is not None and _plausible(cones, xr, N):
                        return _ratio_out(xr[3], xr[:3], True, pattern, its, ys)
                else:
                    # at an unbounded squeeze: the s = 0 certificate (as a batch's polish)
                    out = zero_certificate(cones, y, rho)
                    if out is not None:
                        return _zero_out(out, its, ys)
            if not rough and not gain > RATIO_GAIN * max(rho, 1e-12):
                break
    finite = (~_unbounded(cones, y, s, ops) if batch
              else s > 0.0 and not _unbounded(cones, y, s, ops))
    with np.errstate(all='ignore'):
        if batch:
            N = [np.where(finite, np.clip(v / s, lo, hi), np.inf)
                 for v, lo, hi in zip(y, cones.lo, cones.hi)]
        else:
            N = [min(max(v / s, lo), hi) if finite else math.inf
                 for v, lo, hi in zip(y, cones.lo, cones.hi)]
        # the ratio where the forces are (the box clip can raise it by round-off)
        q = ratios_ys(cones, y, s, ops)
        qN = ratios(cones, N, ops) if (batch or finite) else q
    rho = ops.where(finite, ops.maximum(ops.maximum(qN[0], qN[1]), qN[2]),
                    ops.maximum(ops.maximum(q[0], q[1]), q[2]))
    if batch:
        # the polished members: their exact point (no round trip through y / s); the
        # closed forms' ratio (at an apex, y_i = 0, a finger's ratio is 0 / 0 there)
        done = codes >= 0
        N = [np.where(done, Xc[j], N[j]) for j in range(3)]
        rho = np.where(done, Xc[3], np.where(closed, rz, rho))
        return (rho, N, finite, codes, its) + (((y, s),) if ys else ())
    # every improving step was polished already: nothing certified. At an unbounded
    # squeeze the direction is kept (no faces: a hint, not a certificate) for a warm start
    hint = None
    if not finite:
        tot = y[0] + y[1] + y[2]
        hint = (ZERO, None, tuple(v / tot for v in y)) if tot > 0.0 else None
    return (rho, N, finite, hint, its) + (((y, s),) if ys else ())


#: Directions of the rays along which a batch's ratio iteration looks for its start.
RAY_DIRECTIONS = tuple(sorted({tuple(v / max(d) for v in d)
                               for d in itertools.product((1.0, 2.0, 4.0), repeat=3)}))


def _ray_start(cones, N):
    """
    Batch: ``N``, or the best point of the rays :data:`RAY_DIRECTIONS` where it is better.

    Along a ray ``N = t d`` the least worst ratio is a closed form (:func:`min_max_ratio_1d`).
    On 1 919 finite best efforts of the bench batch the start's worst ratio was 2.8 times
    the least (median; 1.38 after one Dinkelbach step, 1.06 after two); the best of these
    19 rays is 1.06 times it.
    """
    with np.errstate(all='ignore'):
        best = np.max(ratios(cones, N, BATCH), axis=0)
        for d in RAY_DIRECTIONS:
            G = [[[Ga[j] * d[j] for j in range(3)] for Ga in Gi] for Gi in cones.G]
            rc = Cones(cones.g, G, [cones.w[i] * d[i] for i in range(3)],
                       [cones.lo[i] / d[i] for i in range(3)],
                       [cones.hi[i] / d[i] for i in range(3)])
            r, t = min_max_ratio_1d(rc, BATCH)
            better = (r < best) & np.isfinite(t) & (t > 0.0)
            # (a ray may miss the box: its t is then no point of this problem)
            for i in range(3):
                better &= (t * d[i] >= cones.lo[i]) & (t * d[i] <= cones.hi[i])
            N = [np.where(better, t * d[i], N[i]) for i in range(3)]
            best = np.where(better, r, best)
    return N


def _unbounded_closed(cones, its, ys):
    """One grasp: :func:`._plane.unbounded_infimum` as :func:`min_max_ratio` returns, or None."""
    closed, rho, y = _plane.unbounded_infimum(cones, SCALAR)
    return _zero_out((rho, y, None), its, ys) if closed else None


def _zero_start(G, w, Y):
    """
    Prepare the ``s = 0`` tries for directions ``Y`` ``(B, 3)``.

    Returns ``Yz`` (``Y`` with its largest ``y_e`` scaled to one), the worst ratio ``rz``
    there, the surfaces active to 1e-3 ``Sz``, the limit mask ``Lz`` of ``y_e >= 1``, and
    the ``s = 0`` problem's ``(g, lo, hi)``: no load, that lower limit, no upper limits.
    """
    B = len(Y)
    e = np.argmax(Y, axis=1)
    one = np.eye(3)[e]
    with np.errstate(all='ignore'):
        Yz = Y / Y[np.arange(B), e][:, None]
        fz = np.einsum('biaj,bj->bia', G, Yz)
        qz = np.hypot(fz[..., 0], fz[..., 1]) / (w * Yz)
        rz = qz.max(axis=1)
    Sz = qz >= rz[:, None] * (1.0 - 1e-3)
    Lz = np.stack([one > 0, np.zeros((B, 3), bool)], -1).reshape(B, 6)
    return Yz, rz, Sz, Lz, (np.zeros(G.shape[:3]), one, np.full((B, 3), np.inf))


def _surface_masks(B):
    """Return the masks of :data:`SURFACE_PATTERNS` for ``B`` members."""
    out = []
    for pat in SURFACE_PATTERNS:
        Sp = np.zeros((B, 3), bool)
        Sp[:, [el[1] for el in pat]] = True
        out.append(Sp)
    return out


def _run_stage(g, G, w, data, x0, rv, stage, done):
    """
    Newton and certificate on one stage of tries; the first certified try of each member.

    ``data[kind] = (g, lo, hi)`` and ``x0[kind]`` per member for ``kind`` 0 (a finite point)
    and 1 (``s = 0``), ``stage`` a list of ``(kind, members mask, S, L)``. Tries with two
    to four active rows only (one surface alone is a degenerate minimum at best), of
    members not ``done`` (updated). Returns ``(first, kinds, owner, xt, St, Lt)``.
    """
    rows = []
    for kind, use, S_, L_ in stage:
        nr = S_.sum(axis=1) + L_.sum(axis=1)
        m = np.flatnonzero(use & ~done & S_.any(axis=1) & (nr >= 2) & (nr <= 4))
        rows.append((kind, m, S_[m], L_[m]))
    owner = np.concatenate([r[1] for r in rows])
    kinds = np.concatenate([np.full(r[1].size, r[0]) for r in rows])
    St = np.concatenate([r[2] for r in rows])
    Lt = np.concatenate([r[3] for r in rows])
    if not owner.size:
        return owner, kinds, owner, np.zeros((0, 4)), St, Lt
    fk = kinds == 0
    with np.errstate(all='ignore'):
        xt = np.where(fk[:, None], x0[0][owner], x0[1][owner])
        gt, lot, hit = (np.where(fk.reshape((-1,) + (1,) * (a.ndim - 1)), a[owner], b[owner])
                        for a, b in zip(data[0], data[1]))
        Gt, wt = G[owner], w[owner]
        xt = _ratio_newton.newton(gt, Gt, wt, lot, hit, xt, St, Lt)
        ok, lam, surf = _ratio_newton.certify(gt, Gt, wt, lot, hit, xt, St, Lt)[:3]
        top = np.maximum(1.0, np.abs(xt[:, :3]).max(axis=1))
        ok &= (xt[:, :3] >= -1e-12 * top[:, None]).all(axis=1)
        ok &= (xt[:, :3] < CAP).all(axis=1)
        ok &= (np.isfinite(hit) | (xt[:, :3] < 0.1 * CAP)).all(axis=1)
        ok &= xt[:, 3] <= rv[owner] * (1.0 + 1e-9)
        # at a finite point every active cone must carry its share of the multipliers
        # (sum lam_k w_k N_k = 1): the certificate's bound on a better point scales with
        # it, and a blindly tried pattern with a cone at a ~0 multiplier let a plateau pass
        # (2.8x the least ratio, on a load ~1e-8 of min_force). (At s = 0 a cone with no
        # share is common: one finger alone sets the infimum; the tests bound those.)
        share = np.where(St, lam[:, :3] * wt * xt[:, :3], np.inf).min(axis=1)
        ok &= ~fk | (share > MIN_SHARE)
        zk = ~fk
        sig, big = _ratio_newton.sigma(g[owner[zk]], lam[zk], surf[2][zk], St[zk])
        ok[zk] &= sig > MIN_SHARE * big
    first = np.flatnonzero(ok)
    first = first[np.unique(owner[first], return_index=True)[1]]
    done[owner[first]] = True
    return first, kinds, owner, xt, St, Lt


def _polish_members(cones, idx, y, s, rho, finished, Xc, codes, full):
    """
    Batched Newton polish of ratio iterates ``idx``; the certified ones are settled in place.

    Each member is tried on the constraints active at its point (to 1e-3), then (only if
    ``full``, a member's first polish) on each pattern of surfaces (:data:`SURFACE_PATTERNS`),
    all in one :mod:`._ratio_newton` system: at ``N = y / s`` where that is finite, and at
    an unbounded squeeze (``s = 0``, :func:`._ratio_newton.sigma`; no upper limit) where the
    iterate has reached one, as for one grasp. Kept where certified, every active cone of
    a finite point with a share ``lam_k w_k N_k > MIN_SHARE``, and plausible (as
    :func:`_plausible`: forces in range, the ratio no worse than the member's). Settled
    members get their exact point in ``Xc`` and pattern in ``codes`` (finite) or ``s = 0``.

    """
    idx = idx[~finished[idx]]
    if not idx.size:
        return
    sub = cones_subset(cones, idx)
    g, G, w, lo, hi = _ratio_newton.stack(sub)
    B = idx.size
    Y = np.stack([v[idx] for v in y], -1)
    sv, rv = s[idx], rho[idx]
    with np.errstate(all='ignore'):
        far = _unbounded(sub, [Y[:, 0], Y[:, 1], Y[:, 2]], sv, BATCH)
        fin = ~far & (sv > 0.0)
        # s = 0 only where the iterate has got there (as one grasp): at a finite iterate
        # the two can be within the tolerance of each other (a load ~1e-8 of min_force),
        # and the finite point is the useful command
        zer = (far | (sv == 0.0)) & np.isinf(hi).all(axis=1)
        # finite tries: x = (N, rho), the activity at N (limits included) first
        N = Y / sv[:, None]
        scale = np.maximum(1.0, np.abs(N).max(axis=1))[:, None]
        f = g + np.einsum('biaj,bj->bia', G, N)
        q = np.hypot(f[..., 0], f[..., 1]) / (w * N)
        S0 = q >= rv[:, None] * (1.0 - 1e-3)
        # the cones within a tenth of the worst ratio: where the activity above fails,
        # the active set of 612 of the 630 members that a surface pattern settled
        S1 = q >= rv[:, None] * (1.0 - 1e-1)
        low = (lo > 0.0) & (N <= lo + 1e-3 * scale)
        L0 = np.stack([low, ~low & (N >= hi - 1e-3 * scale)], -1).reshape(B, 6)
    # s = 0 tries: g = 0, y scaled to y_e = 1 (a lower limit), no upper limits
    Yz, rz, Sz, Lz, zero_data = _zero_start(G, w, Y)
    x0 = [np.concatenate([N, rv[:, None]], 1), np.concatenate([Yz, rz[:, None]], 1)]
    data = [(g, lo, hi), zero_data]
    pats = _surface_masks(B)
    none = np.zeros((B, 6), bool)
    # the activity first (finite where the point is, s = 0 where it is unbounded), then
    # every surface pattern for the members not settled, the first time only (full): on
    # 5 855 infeasible members, the s = 0 patterns tried again at each later polish took
    # a fifth of the polish's time and settled 30 of 6 764 tries, which the iteration
    # settled all the same (every best effort the same to the last bit without them)
    stages = [[(0, fin, S0, L0), (1, zer, Sz, Lz)]]
    if full:
        stages.append([(0, fin & (S1 != S0).any(axis=1), S1, L0)])
        stages.append([(0, fin, Sp, none) for Sp in pats] + [(1, zer, Sp, Lz) for Sp in pats])
    done = np.zeros(B, bool)
    for stage in stages:
        out = _run_stage(g, G, w, data, x0, rv, stage, done)
        _settle(*out, idx, y, s, rho, finished, Xc, codes)


def zero_certificate(cones, y, rho, pattern=None):
    """
    One grasp: certify that the least worst ratio is approached at an unbounded squeeze.

    ``y`` (3 floats) is the direction of the squeeze (``N = y / s`` with ``s -> 0``), ``rho``
    the worst ratio known. Tries ``pattern`` (surfaces, a tuple of cone indices) if given,
    else the surfaces active at ``y`` and each of :data:`SURFACE_PATTERNS`, as the batch's
    polish does (:func:`_polish_members`). Returns ``(rho*, y*, faces)`` or ``None``. The
    ``s = 0`` problem does not depend on the load (only ``sigma`` does): a warm start on a
    drifting load is one Newton step and a certificate.
    """
    if any(math.isfinite(v) for v in cones.hi):
        return None
    g, G, w, lo, hi = _ratio_newton.stack(batch_of_one(cones))
    Yz, rz, Sz, Lz, zero_data = _zero_start(G, w, np.array([y], dtype=float))
    if pattern is not None:
        Sp = np.zeros((1, 3), bool)
        Sp[0, list(pattern)] = True
        tries = [Sp]
    else:
        tries = [Sz] + _surface_masks(1)
    yes = np.ones(1, bool)
    x0 = [np.concatenate([Yz, rz[:, None]], 1)] * 2
    data = [(g, lo, hi), zero_data]
    first, _, owner, xt, St, _ = _run_stage(g, G, w, data, x0, np.array([rho]),
                                            [(1, yes, S_, Lz) for S_ in tries],
                                            np.zeros(1, bool))
    if not first.size:
        return None
    X = xt[first[0]]
    return float(X[3]), X[:3].tolist(), tuple(np.flatnonzero(St[first[0]]).tolist())


def _settle(first, kinds, owner, xt, St, Lt, idx, y, s, rho, finished, Xc, codes):
    """Write the certified tries ``first`` of :func:`_polish_members` into the iteration."""
    for kind in (0, 1):
        t = first[kinds[first] == kind]
        j = idx[owner[t]]
        X = xt[t]
        tot = X[:, :3].sum(axis=1)
        for i in range(3):
            y[i][j] = X[:, i] / tot
        rho[j] = X[:, 3]
        finished[j] = True
        if kind == 0:
            s[j] = 1.0 / tot
            for i in range(4):
                Xc[i][j] = X[:, i]
            codes[j] = _ratio_newton.codes_of(St[t], Lt[t], _BIT)
        else:
            s[j] = 0.0


def _unbounded(cones, y, s, ops):
    """Whether a force with no upper limit is beyond ``CAP / 10`` at ``N = y / s``."""
    out = False
    for i in range(3):
        hit = ~np.isfinite(cones.hi[i]) & (y[i] >= (0.1 * CAP) * s) if ops.batch else (
            not math.isfinite(cones.hi[i]) and y[i] >= (0.1 * CAP) * s)
        out = (out | hit) if ops.batch else (out or hit)
    return out


def _zero_out(cert, its, ys):
    """Return what :func:`min_max_ratio` returns at a certified infimum at ``s = 0``."""
    rho, y, faces = cert
    tot = y[0] + y[1] + y[2]
    y = [v / tot for v in y]
    out = (rho, [math.inf] * 3, False, (ZERO, faces, tuple(y)), its)
    return out + (((y, 0.0),) if ys else ())


def _ratio_out(rho, N, finite, pattern, its, ys):
    """Return what :func:`min_max_ratio` returns, at a certified (finite) point."""
    out = (rho, N, finite, pattern, its)
    if ys:
        t = N[0] + N[1] + N[2]
        out += (([v / t for v in N], 1.0 / t),)
    return out


def _plausible(cones, x, x0):
    """
    Whether a certified ``x = (N, rho)`` can be the minimum, given a known point ``x0``.

    Certificates are relative to ``|N|``, so a Newton run that diverges to huge forces
    can pass them: the minimum is below :data:`CAP` and no worse than the worst ratio at
    ``x0`` (forces clipped to the box).

    """
    top = max(1.0, abs(x[0]), abs(x[1]), abs(x[2]))
    if not _below_cap(cones, x) or not all(-1e-12 * top <= v < CAP for v in x[:3]):
        return False
    N0 = [min(max(v, cones.lo[i]), cones.hi[i]) for i, v in enumerate(x0[:3])]
    q = ratios(cones, N0, SCALAR)
    return x[3] <= max(q) * (1.0 + 1e-9)


#: At most this many members left in a batched ratio iteration go on one by one.
SCALAR_TAIL = 16


def batch_of_one(cones):
    """Return float :class:`Cones` as a batch of one member (arrays of shape ``(1,)``)."""
    def one(c):
        return [one(v) for v in c] if isinstance(c, (list, tuple)) else np.array([float(c)])
    return Cones(one(cones.g), one(cones.G), one(cones.w), one(cones.lo), one(cones.hi))


def cones_member(cones, j):
    """Return member ``j`` of a batch of :class:`Cones` as floats."""
    def one(c):
        if isinstance(c, list):
            return [one(v) for v in c]
        return float(c[j]) if isinstance(c, np.ndarray) else float(c)
    return Cones(one(cones.g), one(cones.G), one(cones.w), one(cones.lo), one(cones.hi))


def _finish_members(cones, act, y, s, rho, its, Xc, codes):
    """
    Solve the ratio problem of members ``act`` one by one from their points (in place).

    A member settled at a certified finite point gets it in ``Xc`` and its pattern in
    ``codes``, as the batched polish gives them (the least-total stage then skips a strict
    minimum; without them such members went on to one grasp's least total, ~17 ms each).
    """
    for j in act.tolist():
        cj = cones_member(cones, j)
        sj = float(s[j])
        rj = float(rho[j])
        yj = [float(y[i][j]) for i in range(3)]
        if not math.isfinite(rj):
            continue
        if not _unbounded(cj, yj, sj, SCALAR):
            Nj = [v / sj for v in yj]
            out = min_max_ratio(cj, SCALAR, warm=(active_at(cj, Nj, rj), Nj + [rj]), ys=True)
        else:                   # an unbounded squeeze: nothing to polish
            out = min_max_ratio(cj, SCALAR, start=(yj, sj), ys=True)
        r1, it, (y1, s1) = out[0], out[4], out[5]
        its[j] += it
        if r1 <= rj and s1 >= 0.0:
            for i in range(3):
                y[i][j] = y1[i]
            s[j] = s1
            rho[j] = r1
            pat = out[3]
            if out[2] and pat and pat[0] != ZERO:
                codes[j] = encode(pat)
                for i in range(3):
                    Xc[i][j] = out[1][i]
                Xc[3][j] = r1


def _below_cap(cones, x):
    """Whether no uncapped force of ``x`` is near :data:`CAP` (floats)."""
    return not any(not math.isfinite(cones.hi[i]) and x[i] >= 0.1 * CAP for i in range(3))


def _dinkelbach_step(cones, y, s, rho, ops, tol=1e-11, plain=False):
    """One Dinkelbach step from ``N = y / s``: ``(y, s, worst ratio, its, state)``."""
    zero = 0.0 * (y[0] + cones.w[0])
    # slacks scaled by the current denominators (superlinear convergence), floored so that
    # an idle finger does not hold the others back; ``plain``: all scaled alike
    den = [cones.w[i] * y[i] for i in range(3)]
    dmax = ops.maximum(ops.maximum(den[0], den[1]), den[2])
    d = [ops.where(plain, dmax, ops.maximum(v, 1e-6 * dmax)) for v in den]
    coords, (x0, x1) = _simplex_coords(y, ops)
    s_ref = ops.maximum(s, 1.0)
    prob = _ratio_problem(cones, rho, d, zero, ops, coords, s_ref, ops.maximum(rho, 1.0))
    # (a batch step waits for its slowest member: a few stragglers stop at the iteration
    # cap; their point is usually an improving one all the same)
    x, Z, Zl, Sl, err, it = ipm(prob, [x0 + zero, x1 + zero, s / s_ref + zero, zero], ops,
                                tol=tol, max_iter=BATCH_RATIO_ITER if ops.batch else 40)
    c0, c1, k = coords
    yn = [ops.maximum(c0[i] * x[0] + c1[i] * x[1] + k[i], 0.0) for i in range(3)]
    sn = ops.maximum(x[2], 0.0) * s_ref
    q = ratios_ys(cones, yn, sn, ops)
    rnew = ops.maximum(ops.maximum(q[0], q[1]), q[2])
    # the new point must lie in the box
    with ops.quiet():
        for i in range(3):
            tol_i = 1e-12 * (sn * (1.0 + ops.abs(cones.lo[i])) + 1e-300)
            inside = yn[i] >= sn * cones.lo[i] - tol_i
            hi = cones.hi[i]
            inside = (inside & ((hi == math.inf) | (yn[i] <= sn * hi * (1.0 + 1e-12)))) \
                if ops.batch else (inside and (hi == math.inf
                                               or yn[i] <= sn * hi * (1.0 + 1e-12)))
            rnew = ops.where(inside, rnew, math.inf)
    if ops.batch:
        rnew = np.where(np.isfinite(err), rnew, np.inf)
    return yn, sn, rnew, it, (prob, x, Z, Zl, Sl)


def _polish_ratio(cones, N, rho, last):
    """Newton polish of a Dinkelbach result (scalar mode); ``(None, None)`` on failure."""
    prob, x, Z, Zl, Sl = last
    pat = []
    for i in range(3):
        s0 = _cone_val(prob, i, x)[0]
        z0 = Z[i][0]
        q = z0 / (abs(s0) + abs(z0) + 1e-300)
        if q >= 1e-3:
            pat.append((APEX, i) if (q > 0.999 and cones.lo[i] <= 0.0) else (SURFACE, i))
    rows = []
    for i in range(3):
        rows.append((LOWER, i))
        rows.append((UPPER, i))
    for el, r_ in zip(rows, range(len(Zl))):
        if Zl[r_] > Sl[r_] and not (el[0] == LOWER and (APEX, el[1]) in pat):
            if el[0] == LOWER and cones.lo[el[1]] <= 0.0:
                continue
            if el[0] == UPPER and cones.hi[el[1]] == math.inf:
                continue            # that row is s >= 0
            pat.append(el)
    xp = list(N) + [rho]
    tried = set()
    # the sub-problem's multipliers first, then what is active at the point itself (a
    # face of minimisers: the sub-problem's regularisation pulls towards its least
    # total end, where one more constraint is active with a zero multiplier)
    for pattern in (_trim(tuple(pat), 4), active_at(cones, N, rho)):
        if pattern in tried:
            continue
        tried.add(pattern)
        out = active_newton(cones, RATIO, pattern, xp, 3, fewest=1)
        if out[0] is not None:
            return out[0], out[1]
    return None, None


def active_at(cones, N, rho, tol=1e-7):
    """Return the ratio problem's constraints active at ``(N, rho)`` to ``tol`` (a pattern)."""
    q = ratios(cones, N, SCALAR)
    scale = max(1.0, max(abs(v) for v in N))
    pat = [(SURFACE, i) for i in range(3) if q[i] >= rho * (1.0 - tol)]
    for i in range(3):
        if cones.lo[i] > 0.0 and N[i] <= cones.lo[i] + tol * scale:
            pat.append((LOWER, i))
        elif N[i] >= cones.hi[i] - tol * scale:
            pat.append((UPPER, i))
    return _trim(tuple(pat), 4)


def active_newton(cones, kind, pattern, x, tries, max_iter=20, fewest=None):
    """
    Newton's method from an active set ``pattern``, with active-set updates (floats).

    Returns ``(pattern, x, iterations)`` of a certified KKT point, or ``(None, x, its)``
    with ``x`` the last point reached; up to ``tries`` patterns are tried (one primal
    change each: drop the most negative multiplier, add the worst violation), each with
    between ``fewest`` (default ``n - 1``) and ``n`` rows.

    """
    n = len(_C[kind])
    lowest = n - 1 if fewest is None else fewest
    its = 0
    for _ in range(tries):
        if not lowest <= pattern_rows(pattern) <= n:
            break
        try:
            x1, lam, it, conv = newton(cones, kind, pattern, x, SCALAR, max_iter=max_iter)
            its += it
            ok, viol, neg = certify(cones, kind, pattern, x1, lam, SCALAR)
            ok = ok and conv
        except (ZeroDivisionError, ValueError, OverflowError):
            break
        if ok:
            return pattern, x1, its
        pattern = _update(pattern, viol, neg, n, lowest)
        if pattern is None:
            break
        x = x1
    return None, x, its


# ------------------------------------------------------------------------------------
# One actuator: N_1 = N_2 = N_3 (closed forms)
# ------------------------------------------------------------------------------------
def _equal_data(cones, ops):
    """``f_i(t 1) = g_i + t a_i``: returns ``a_i``, the box ``[L, U]`` on ``t``."""
    a = [[cones.G[i][r][0] + cones.G[i][r][1] + cones.G[i][r][2] for r in range(2)]
         for i in range(3)]
    L = ops.maximum(ops.maximum(cones.lo[0], cones.lo[1]), cones.lo[2])
    U = ops.minimum(ops.minimum(cones.hi[0], cones.hi[1]), cones.hi[2])
    return a, L, U


def equal_forces(cones, ops):
    """
    ``min t`` s.t. ``|g_i + t a_i| <= w_i t``, ``t`` in ``[max lo, min hi]``.

    In ``s = 1/t`` each cone is a convex quadratic inequality
    ``|g_i|^2 s^2 + 2 g_i.a_i s + |a_i|^2 - w_i^2 <= 0``; the smallest ``t`` is one over
    the largest feasible ``s``.

    Returns
    -------
    t : component
        The common force (NaN where infeasible).
    feasible : bool or bool array

    """
    if not ops.batch:
        g = [cones.g[i][a] for i in range(3) for a in range(2)]
        G = [cones.G[i][a][j] for i in range(3) for a in range(2) for j in range(3)]
        t = _walk.equal_force(g, G, cones.w, cones.lo, cones.hi)
        return t, t == t
    a, L, U = _equal_data(cones, ops)
    with ops.quiet():
        s_lo = np.where(np.isfinite(U), 1.0 / U, 0.0)
        s_hi = np.where(L > 0, 1.0 / L, np.inf)
        feas = (L <= U)
        zero_ok = L <= 0.0
        for i in range(3):
            g0, g1 = cones.g[i]
            a0, a1 = a[i]
            gg = g0 * g0 + g1 * g1
            ga = g0 * a0 + g1 * a1
            aa = a0 * a0 + a1 * a1 - cones.w[i] * cones.w[i]
            disc = ga * ga - gg * aa
            sq = ops.sqrt(ops.maximum(disc, 0.0))
            # roots of gg s^2 + 2 ga s + aa (gg > 0); numerically stable forms (as in
            # _walk.equal_force, the one-grasp version)
            pos = gg > 0
            qq = -(ga + np.where(ga >= 0, sq, -sq))
            r1 = np.where(qq != 0, aa / qq, 0.0)
            r2 = np.where(pos, qq / np.where(pos, gg, 1.0), 0.0)
            s1 = np.where(pos, np.minimum(r1, r2), -np.inf)
            s2 = np.where(pos, np.maximum(r1, r2), np.inf)
            ok_i = np.where(pos, disc >= 0, aa <= 0)
            zero_ok = zero_ok & ~pos
            feas = feas & ok_i
            s_lo = ops.maximum(s_lo, s1)
            s_hi = ops.minimum(s_hi, s2)
        feas = feas & (s_lo <= s_hi) & (s_hi > 0)
        t = np.where(feas, np.where(np.isfinite(s_hi), 1.0 / s_hi, 0.0), np.nan)
        t = np.where(feas & np.isinf(s_hi) & ~zero_ok, np.nan, t)
        feas = feas & np.isfinite(t)
        t = np.where(feas, np.maximum(t, L), np.nan)
        return t, feas


def min_max_ratio_1d(cones, ops):
    """
    ``min over t in [max lo, min hi] of max_i |g_i + t a_i| / (w_i t)``, exactly.

    In ``s = 1/t`` the ratios ``|g_i s + a_i| / w_i`` are convex, so the minimum of
    their maximum is at an end of the interval, at the minimiser of one of them, or
    where two of them cross (roots of a quadratic); all candidates are evaluated.

    Returns
    -------
    rho : component
    t : component
        The minimiser (``inf`` where the infimum is only approached as ``t -> inf``).

    """
    a, L, U = _equal_data(cones, ops)
    batch = ops.batch
    with np.errstate(all='ignore'):
        if batch:
            s_min = np.where(np.isfinite(U), 1.0 / U, 0.0)
            s_max = np.where(L > 0, 1.0 / L, np.inf)
        else:
            s_min = 1.0 / U if U < math.inf else 0.0
            s_max = 1.0 / L if L > 0.0 else math.inf
        # phi_i(s)^2 = A_i s^2 + 2 B_i s + C_i
        A, Bq, C = [], [], []
        for i in range(3):
            g0, g1 = cones.g[i]
            a0, a1 = a[i]
            w2 = cones.w[i] * cones.w[i]
            A.append((g0 * g0 + g1 * g1) / w2)
            Bq.append((g0 * a0 + g1 * a1) / w2)
            C.append((a0 * a0 + a1 * a1) / w2)
        cands = [s_min, s_max]
        for i in range(3):
            cands.append(ops.where(A[i] > 0, -Bq[i] / A[i], s_min) if batch else (
                -Bq[i] / A[i] if A[i] > 0.0 else s_min))
        for i in range(3):
            for j in range(i + 1, 3):
                qa, qb, qc = A[i] - A[j], Bq[i] - Bq[j], C[i] - C[j]
                disc = qb * qb - qa * qc
                sq = ops.sqrt(ops.maximum(disc, 0.0))
                if batch:
                    lin = np.abs(qa) <= 1e-14 * (np.abs(A[i]) + np.abs(A[j]) + 1e-300)
                    r_lin = np.where(qb != 0, -qc / (2.0 * qb), s_min)
                    r1 = np.where(lin, r_lin, (-qb + sq) / np.where(lin, 1.0, qa))
                    r2 = np.where(lin, r_lin, (-qb - sq) / np.where(lin, 1.0, qa))
                    r1 = np.where(disc >= 0, r1, s_min)
                    r2 = np.where(disc >= 0, r2, s_min)
                else:
                    if disc < 0.0:
                        continue
                    if abs(qa) <= 1e-14 * (abs(A[i]) + abs(A[j]) + 1e-300):
                        if qb == 0.0:
                            continue
                        r1 = r2 = -qc / (2.0 * qb)
                    else:
                        r1, r2 = (-qb + sq) / qa, (-qb - sq) / qa
                cands += [r1, r2]
        best = None
        best_s = None
        for s in cands:
            s = ops.minimum(ops.maximum(s, s_min), s_max)
            worst = None
            for i in range(3):
                if batch:
                    v = np.where(np.isinf(s), np.where(A[i] > 0, np.inf,
                                                       np.sqrt(np.maximum(C[i], 0.0))),
                                 np.sqrt(np.maximum(A[i] * s * s + 2 * Bq[i] * s + C[i], 0.0)))
                else:
                    if s == math.inf:
                        v = math.inf if A[i] > 0.0 else math.sqrt(max(C[i], 0.0))
                    else:
                        v = math.sqrt(max(A[i] * s * s + 2.0 * Bq[i] * s + C[i], 0.0))
                worst = v if worst is None else ops.maximum(worst, v)
            if best is None:
                best, best_s = worst, s
            elif batch:
                take = worst < best
                best = np.where(take, worst, best)
                best_s = np.where(take, s, best_s)
            elif worst < best:
                best, best_s = worst, s
        if batch:
            t = np.where(best_s > 0, 1.0 / best_s, np.inf)
        else:
            t = 1.0 / best_s if best_s > 0.0 else math.inf
        return best, t


# ------------------------------------------------------------------------------------
# Batches
# ------------------------------------------------------------------------------------
def _take(c, idx):
    """Components ``c`` (nested lists of arrays/floats) restricted to members ``idx``."""
    if isinstance(c, list):
        return [_take(v, idx) for v in c]
    if isinstance(c, np.ndarray):
        return c[idx]
    return c


def cones_subset(cones, idx):
    """Return the :class:`Cones` of the members ``idx``."""
    return Cones(_take(cones.g, idx), _take(cones.G, idx), _take(cones.w, idx),
                 _take(cones.lo, idx), _take(cones.hi, idx))


def polish_batch(cones, kind, codes, x, *, max_iter=20):
    """
    Newton on each member's active set (grouped by pattern) and certify.

    Parameters
    ----------
    cones : Cones
        Array components, ``B`` members.
    kind : {'sum', 'max', 'ratio'}
        Which problem.
    codes : int array (B,)
        Pattern codes (:func:`encode`).
    x : list of n arrays (B,)
        Starting points.
    max_iter : int
        Newton iteration limit.

    Returns
    -------
    x : list of n arrays
        Polished points (the input where not certified).
    ok : bool array (B,)
        Certified.
    iterations : int array (B,)

    """
    n = len(_C[kind])
    x = [np.array(v, dtype=float) for v in x]
    ok = np.zeros(codes.shape, bool)
    its = np.zeros(codes.shape, int)
    with np.errstate(all='ignore'):
        for code in np.unique(codes):
            pattern = decode(int(code))
            if pattern_rows(pattern) not in (n, n - 1):
                continue
            idx = np.nonzero(codes == code)[0]
            sub = cones_subset(cones, idx)
            xs = [v[idx] for v in x]
            xn, lam, it, conv = newton(sub, kind, pattern, xs, BATCH, max_iter=max_iter)
            good = certify(sub, kind, pattern, xn, lam, BATCH)[0] & conv
            sel = idx[good]
            for j in range(n):
                x[j][sel] = xn[j][good]
            ok[sel] = True
            its[idx] += it
    return x, ok, its


def guess_codes_batch(cones, kind, prob, x, Z, Zl, Sl):
    """Pattern codes from an interior-point solution, trimmed to ``n`` rows."""
    n = len(_C[kind])
    codes = guess_pattern(cones, kind, prob, x, Z, Zl, Sl, BATCH)
    out = np.empty_like(codes)
    cache = {}
    for code in np.unique(codes):
        c = int(code)
        if c not in cache:
            cache[c] = encode(_trim(decode(c), n))
        out[codes == code] = cache[c]
    return out


#: Pattern codes of :data:`._batch_sum.PATTERNS` (the vertex and the edges).
_FAST_CODES = np.array([encode(tuple((SURFACE, i) for i in S)) for S in _batch_sum.PATTERNS])


def _fast_batch(cones):
    """
    Cold batch ``min sum N`` by :func:`._batch_sum.solve` (vertex and edge Newton, certified).

    Every member starts at the one-actuator point (or the friction-free guess). Whatever is
    not certified is left to the interior point.

    Returns
    -------
    x : list of 3 arrays
    ok : bool array
        Certified.
    codes : int array
        Their pattern codes.
    iterations : int array

    """
    B = np.shape(cones.w[0] + 0.0 * cones.g[0][0])[0]

    def rows(vs):
        return np.stack([np.broadcast_to(np.asarray(v, float), (B,)) for v in vs])

    with np.errstate(all='ignore'):
        t, feas = equal_forces(cones, BATCH)
        naive = start_point(cones, SUM, BATCH)
        use = feas & (t > 0) & np.isfinite(t)
        x0 = rows([np.where(use, t, naive[i]) for i in range(3)])
    g = rows([cones.g[i][a] for i in range(3) for a in range(2)])
    G = rows([cones.G[i][a][j] for i in range(3) for a in range(2) for j in range(3)])
    N, pat, its = _batch_sum.solve(g, G, rows(cones.w), rows(cones.lo), rows(cones.hi), x0)
    ok = pat >= 0
    codes = np.where(ok, _FAST_CODES[np.maximum(pat, 0)], -1)
    return [N[0], N[1], N[2]], ok, codes, its


def solve_batch(cones, kind, *, warm=None, start=None, max_iter=40, defer=None):
    """
    Solve a batch: warm Newton where given, else interior point and polish.

    Parameters
    ----------
    cones : Cones
        Array components.
    kind : {'sum', 'max'}
        The objective.
    warm : (codes, x) or None
        Pattern codes (``-1``: none) and points of previous solutions.
    start : list of n arrays, optional
        Starting points of the interior-point method.
    max_iter : int
        Interior-point iteration limit.
    defer : bool array, optional
        Members left unsolved where the warm start and the vertex and edge Newton fail:
        the interior point is not run on them (the caller decides their feasibility first).

    Returns
    -------
    x : list of n arrays
    solved : bool array
        A solution was found (certified, or interior point with small error).
    codes : int array
        Certified pattern codes (``-1`` where not certified).
    iterations : int array

    """
    n = 3 if kind == SUM else 4
    B = np.shape(cones.w[0] + 0.0 * cones.g[0][0])[0]
    x = [np.full(B, np.nan) for _ in range(n)]
    solved = np.zeros(B, bool)
    codes = np.full(B, -1, np.int64)
    its = np.zeros(B, int)
    if warm is not None:
        wcodes, wx = warm
        have = wcodes >= 0
        if np.any(have):
            idx = np.nonzero(have)[0]
            sub = cones_subset(cones, idx)
            xs, ok, it = polish_batch(sub, kind, wcodes[idx], [v[idx] for v in wx],
                                      max_iter=8)
            its[idx] += it
            sel = idx[ok]
            for j in range(n):
                x[j][sel] = xs[j][ok]
            solved[sel] = True
            codes[sel] = wcodes[sel]
    if kind == SUM and start is None and WALK:
        rest = np.nonzero(~solved)[0]
        if rest.size:
            xf, okf, codef, itf = _fast_batch(cones_subset(cones, rest))
            its[rest] += itf
            sel = rest[okf]
            for j in range(3):
                x[j][sel] = xf[j][okf]
            solved[sel] = True
            codes[sel] = codef[okf]
    rest = np.nonzero(~solved if defer is None else ~solved & ~defer)[0]
    if rest.size:
        sub = cones_subset(cones, rest)
        prob = grip_problem(sub, kind, np.zeros(rest.size))
        x0 = start_point(sub, kind, BATCH) if start is None else [v[rest] for v in start]
        xi, Z, Zl, Sl, err, it = ipm(prob, x0, BATCH, tol=IPM_TOL, max_iter=max_iter)
        its[rest] += it
        near = err <= 1e-4
        gc = guess_codes_batch(sub, kind, prob, xi, Z, Zl, Sl)
        gc = np.where(near, gc, -1)
        xp, ok, it = polish_batch(sub, kind, np.where(near, gc, 0), xi)
        ok &= near
        its[rest] += it
        redo = np.nonzero(near & ~ok & (err > 1e-10))[0]
        if redo.size:
            # no certified active set (degenerate optima): the interior point alone,
            # pushed to full accuracy
            sub2 = cones_subset(sub, redo)
            prob2 = grip_problem(sub2, kind, np.zeros(redo.size))
            x2, _, _, _, err2, it2 = ipm(prob2, [v[redo] for v in x0], BATCH, tol=1e-11,
                                         max_iter=60)
            for j in range(n):
                xi[j][redo] = x2[j]
            err = err.copy()
            err[redo] = err2
            its[rest[redo]] += it2
        for j in range(n):
            x[j][rest] = np.where(ok, xp[j], xi[j])
        acc = ok | (err <= 1e-6)
        solved[rest] = acc
        codes[rest] = np.where(ok, gc, -1)
        for j in range(n):
            x[j][rest[~acc]] = np.nan
    return x, solved, codes, its


# ------------------------------------------------------------------------------------
# One grasp, objective 'sum': unrolled warm start (the 1 kHz path)
# ------------------------------------------------------------------------------------
def fast_sum(g, G, k, lo, hi, pattern, N, max_iter=8, tol=1e-9):
    """
    Warm Newton and certificate for ``min sum N``, Python floats, no lists in the loop.

    Same method as :func:`newton` + :func:`certify` for a pattern of surfaces (``'s'``)
    and limits (``'l'``, ``'u'``) with 2 or 3 rows, unrolled for speed.

    Parameters
    ----------
    g : list of 6 floats
        ``g_ia`` finger-major (scaled).
    G : list of 18 floats
        ``G_iaj``, index ``6 i + 3 a + j``.
    k : list of 3 floats
        Cone slopes ``mu_i / s``.
    lo : list of 3 floats
        Lower force limits (scaled).
    hi : list of 3 floats
        Upper force limits (scaled, may be inf).
    pattern : tuple of elements
        The active set to try.
    N : list of 3 floats
        Starting point.
    max_iter : int
        Newton iteration limit.
    tol : float
        Relative tolerance of the certificate.

    Returns
    -------
    N : list of 3 floats or None
        The certified optimum, ``None`` if this pattern does not certify.
    f : list of 6 floats
        Friction at ``N`` (tangent frames).
    iterations : int

    """
    m = len(pattern)
    if m not in (2, 3):
        return None, None, 0
    for el in pattern:
        if el[0] not in 'slu':
            return None, None, 0
    sqrt = math.sqrt
    n0, n1, n2 = N
    lam = None
    it = 0
    try:
        for it in range(1, max_iter + 1):
            rows, res, hs = _fast_rows(g, G, k, lo, hi, pattern, n0, n1, n2)
            if m == 3:
                d0, d1, d2 = _walk.vertex_step(rows, res)
            else:
                if lam is None:     # least-squares multipliers: R R^T lam = -R c
                    (a0, a1, a2), (b0, b1, b2) = rows
                    gaa = a0 * a0 + a1 * a1 + a2 * a2
                    gab = a0 * b0 + a1 * b1 + a2 * b2
                    gbb = b0 * b0 + b1 * b1 + b2 * b2
                    idet = 1.0 / (gaa * gbb - gab * gab)
                    ca, cb = a0 + a1 + a2, b0 + b1 + b2
                    lam = (-(gbb * ca - gab * cb) * idet, -(gaa * cb - gab * ca) * idet)
                out = _walk.edge_step(rows, res, hs, lam)
                if out is None:
                    return None, None, it
                (d0, d1, d2), lam = out
            n0 += d0
            n1 += d1
            n2 += d2
            # a step this small leaves an error at rounding level (an edge's multipliers
            # converge a little slower than quadratically: a step of 3e-6 left 2e-10)
            if max(abs(d0), abs(d1), abs(d2)) <= 1e-9 * max(1.0, abs(n0), abs(n1), abs(n2)):
                break
        else:
            # not converged: a point still on its way can pass the certificate (from a
            # rough start, such as an interior point's early iterate; see newton's
            # ``converged``)
            return None, None, it
        # certificate at the final point
        rows, res, hs = _fast_rows(g, G, k, lo, hi, pattern, n0, n1, n2)
        scale = max(1.0, abs(n0), abs(n1), abs(n2))
        ptol = tol * scale
        # (every test written so that NaN fails it, as in certify)
        for v in res:
            if not abs(v) <= ptol:
                return None, None, it
        for (row_k, q0, q1, q2, r) in hs:
            if not r > 1e-7 * scale:
                return None, None, it
        if m == 3:
            lam = _walk.vertex_multipliers(rows)
            if lam is None:
                return None, None, it
        else:
            (a0, a1, a2), (b0, b1, b2) = rows
            gaa = a0 * a0 + a1 * a1 + a2 * a2
            gab = a0 * b0 + a1 * b1 + a2 * b2
            gbb = b0 * b0 + b1 * b1 + b2 * b2
            idet = 1.0 / (gaa * gbb - gab * gab)
            ca, cb = a0 + a1 + a2, b0 + b1 + b2
            la = -(gbb * ca - gab * cb) * idet
            lb = -(gaa * cb - gab * ca) * idet
            lam = (la, lb)
            if not (abs(1.0 + a0 * la + b0 * lb) <= tol and abs(1.0 + a1 * la + b1 * lb) <= tol
                    and abs(1.0 + a2 * la + b2 * lb) <= tol):
                return None, None, it
        for v in lam:
            if not -tol <= v < math.inf:
                return None, None, it
        f = _walk.friction6(g, G, n0, n1, n2)
        Nl = (n0, n1, n2)
        act = set(pattern)
        for i in range(3):
            if ('s', i) not in act:
                if not sqrt(f[2 * i] * f[2 * i] + f[2 * i + 1] * f[2 * i + 1]) - k[i] * Nl[i] \
                        <= ptol:
                    return None, None, it
            if ('l', i) not in act and not lo[i] - Nl[i] <= ptol:
                return None, None, it
            if ('u', i) not in act and not Nl[i] - hi[i] <= ptol:
                return None, None, it
    except (ZeroDivisionError, OverflowError, ValueError):
        return None, None, it
    return [n0, n1, n2], f, it


def _fast_rows(g, G, k, lo, hi, pattern, n0, n1, n2):
    """Rows, residuals and surface Hessian data of :func:`fast_sum`'s pattern."""
    rows, res, hs = [], [], []
    Nl = (n0, n1, n2)
    for typ, i in pattern:
        if typ == 's':
            b = 6 * i
            Gb0, Gb1, Gb2, Gb3, Gb4, Gb5 = G[b:b + 6]
            f0 = g[2 * i] + Gb0 * n0 + Gb1 * n1 + Gb2 * n2
            f1 = g[2 * i + 1] + Gb3 * n0 + Gb4 * n1 + Gb5 * n2
            r = math.sqrt(f0 * f0 + f1 * f1)
            u0, u1 = f0 / r, f1 / r
            row = [Gb0 * u0 + Gb3 * u1, Gb1 * u0 + Gb4 * u1, Gb2 * u0 + Gb5 * u1]
            row[i] -= k[i]
            hs.append((len(rows), Gb3 * u0 - Gb0 * u1, Gb4 * u0 - Gb1 * u1,
                       Gb5 * u0 - Gb2 * u1, r))
            rows.append(row)
            res.append(r - k[i] * Nl[i])
        elif typ == 'l':
            rows.append(_NEG_E[i])
            res.append(lo[i] - Nl[i])
        else:
            rows.append(_POS_E[i])
            res.append(Nl[i] - hi[i])
    return rows, res, hs


_NEG_E = ((-1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))
_POS_E = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


# ------------------------------------------------------------------------------------
# One grasp, objective 'sum': unrolled interior point (the cold path)
# ------------------------------------------------------------------------------------
def ipm_sum(g, G, k, lin, tol=IPM_TOL, max_iter=40):
    """
    :func:`ipm` for ``min sum N`` of one grasp, unrolled over the three cones.

    Same iteration as :func:`_ipm_step` (Nesterov-Todd scaling, Mehrotra
    predictor-corrector, one refinement step) for the cones ``(k_i N_i, g_i + G_i N)`` and
    the rows ``sign N_j + off >= 0``, in Python floats with the cone maps' sparsity used.

    Parameters
    ----------
    g : list of 6 floats
        ``g_ia`` finger-major (scaled).
    G : list of 18 floats
        ``G_iaj``, index ``6 i + 3 a + j``.
    k : list of 3 floats
        Cone slopes ``mu_i / s``.
    lin : list of (j, sign, off)
        The linear rows (force limits).
    tol : float
        Target relative KKT error.
    max_iter : int
        Iteration limit.

    Returns
    -------
    As :func:`ipm`: ``x, z, zl, sl, err, iterations``.

    """
    sqrt = math.sqrt
    # start: each finger alone, pushed into the cones; z at the cones' axes
    x = [max(math.hypot(g[2 * i], g[2 * i + 1]) / k[i], 1e-3) for i in range(3)]
    for (j, sg, off) in lin:
        if sg < 0:
            x[j] = min(x[j], off)
    L = len(lin)
    f = _f6(g, G, x)
    S = [[k[i] * x[i], f[2 * i], f[2 * i + 1]] for i in range(3)]
    Sl = [sg * x[j] + off for (j, sg, off) in lin]
    shift = 1.0
    for s0, s1, s2 in S:
        shift = max(shift, sqrt(s1 * s1 + s2 * s2) - s0 + 1.0)
    for v in Sl:
        shift = max(shift, 1.0 - v)
    for s in S:
        s[0] += shift
    Sl = [v + shift for v in Sl]
    Z = [[1.0, 0.0, 0.0] for _ in range(3)]
    Zl = [1.0] * L
    # C_i = k^2 e_i e_i^T - G_i^T G_i (upper triangle, row-major: 00 01 02 11 12 22)
    Cm = []
    for i in range(3):
        b = 6 * i
        p0, p1, p2, q0, q1, q2 = G[b:b + 6]
        c = [-(p0 * p0 + q0 * q0), -(p0 * p1 + q0 * q1), -(p0 * p2 + q0 * q2),
             -(p1 * p1 + q1 * q1), -(p1 * p2 + q1 * q2), -(p2 * p2 + q2 * q2)]
        c[(0, 3, 5)[i]] += k[i] * k[i]
        Cm.append(c)
    state = (x, S, Z, Sl, Zl)
    its = 0
    err = math.inf
    try:
        for _ in range(max_iter):
            res = _sum_residuals(g, G, k, lin, state)
            err = res[4]
            if not err > tol:
                break
            state = _sum_step(g, G, k, lin, Cm, state, res)
            its += 1
        err = _sum_residuals(g, G, k, lin, state)[4]
    except (ZeroDivisionError, OverflowError, ValueError):
        pass
    x, S, Z, Sl, Zl = state
    return x, Z, Zl, Sl, err, its


def _f6(g, G, x):
    n0, n1, n2 = x
    return [g[r] + G[3 * r] * n0 + G[3 * r + 1] * n1 + G[3 * r + 2] * n2 for r in range(6)]


def _sum_residuals(g, G, k, lin, state):
    x, S, Z, Sl, Zl = state
    f = _f6(g, G, x)
    rp = []
    mnorm = max(1.0, max(abs(v) for v in g))
    xnorm = max(1.0, abs(x[0]), abs(x[1]), abs(x[2]))
    err_p = 0.0
    for i in range(3):
        s = S[i]
        r = (s[0] - k[i] * x[i], s[1] - f[2 * i], s[2] - f[2 * i + 1])
        rp.append(r)
        err_p = max(err_p, abs(r[0]), abs(r[1]), abs(r[2]))
    rpl = []
    for (j, sg, off), sl in zip(lin, Sl):
        mnorm = max(mnorm, abs(off))
        r = sl - sg * x[j] - off
        rpl.append(r)
        err_p = max(err_p, abs(r))
    rd = [1.0, 1.0, 1.0]
    for i in range(3):
        z0, z1, z2 = Z[i]
        b = 6 * i
        rd[0] -= G[b] * z1 + G[b + 3] * z2
        rd[1] -= G[b + 1] * z1 + G[b + 4] * z2
        rd[2] -= G[b + 2] * z1 + G[b + 5] * z2
        rd[i] -= k[i] * z0
    for (j, sg, off), zl in zip(lin, Zl):
        rd[j] -= sg * zl
    gap = 0.0
    for s, z in zip(S, Z):
        gap += s[0] * z[0] + s[1] * z[1] + s[2] * z[2]
    for sl, zl in zip(Sl, Zl):
        gap += sl * zl
    pobj = x[0] + x[1] + x[2]
    err = max(gap / max(1.0, abs(pobj)), err_p / (mnorm * xnorm),
              max(abs(rd[0]), abs(rd[1]), abs(rd[2])))
    return rp, rpl, rd, gap, err


def _sum_step(g, G, k, lin, Cm, state, res):
    """One Mehrotra step of :func:`ipm_sum`."""
    x, S, Z, Sl, Zl = state
    rp, rpl, rd, gap, _ = res
    sqrt = math.sqrt
    L = len(lin)
    mu = gap / (3 + L)
    W, IE, LAM = [], [], []
    h00 = h01 = h02 = h11 = h12 = h22 = 0.0
    for i in range(3):
        s0, s1, s2 = S[i]
        z0, z1, z2 = Z[i]
        ss = sqrt(s0 * s0 - s1 * s1 - s2 * s2)
        zs = sqrt(z0 * z0 - z1 * z1 - z2 * z2)
        a0, a1, a2 = s0 / ss, s1 / ss, s2 / ss
        b0, b1, b2 = z0 / zs, z1 / zs, z2 / zs
        gam2 = 2.0 * sqrt((1.0 + a0 * b0 + a1 * b1 + a2 * b2) * 0.5)
        w0, w1, w2 = (a0 + b0) / gam2, (a1 - b1) / gam2, (a2 - b2) / gam2
        eta = sqrt(ss / zs)
        t = w1 * z1 + w2 * z2
        cc = z0 + t / (1.0 + w0)
        LAM.append((eta * (w0 * z0 + t), eta * (z1 + cc * w1), eta * (z2 + cc * w2)))
        W.append((w0, w1, w2))
        IE.append(1.0 / eta)
        b = 6 * i
        # v = M^T J w = k w0 e_i - G_i^T (w1, w2)
        v0 = -(G[b] * w1 + G[b + 3] * w2)
        v1 = -(G[b + 1] * w1 + G[b + 4] * w2)
        v2 = -(G[b + 2] * w1 + G[b + 5] * w2)
        if i == 0:
            v0 += k[0] * w0
        elif i == 1:
            v1 += k[1] * w0
        else:
            v2 += k[2] * w0
        ie2 = 1.0 / (eta * eta)
        c = Cm[i]
        h00 += (2.0 * v0 * v0 - c[0]) * ie2
        h01 += (2.0 * v0 * v1 - c[1]) * ie2
        h02 += (2.0 * v0 * v2 - c[2]) * ie2
        h11 += (2.0 * v1 * v1 - c[3]) * ie2
        h12 += (2.0 * v1 * v2 - c[4]) * ie2
        h22 += (2.0 * v2 * v2 - c[5]) * ie2
    LAML, DL, SDL = [], [], []
    for (j, sg, off), sl, zl in zip(lin, Sl, Zl):
        LAML.append(sqrt(sl * zl))
        dl = zl / sl
        DL.append(dl)
        SDL.append(sqrt(dl))
        if j == 0:
            h00 += dl
        elif j == 1:
            h11 += dl
        else:
            h22 += dl
    reg = 1e-13 * max(h00, h11, h22) + 1e-300
    h00 += reg
    h11 += reg
    h22 += reg
    # Cholesky
    l00 = sqrt(h00)
    l10 = h01 / l00
    l20 = h02 / l00
    l11 = sqrt(h11 - l10 * l10)
    l21 = (h12 - l20 * l10) / l11
    l22 = sqrt(h22 - l20 * l20 - l21 * l21)

    def solve(b0, b1, b2):
        y0 = b0 / l00
        y1 = (b1 - l10 * y0) / l11
        y2 = (b2 - l20 * y0 - l21 * y1) / l22
        x2 = y2 / l22
        x1 = (y1 - l21 * x2) / l11
        return (y0 - l10 * x1 - l20 * x2) / l00, x1, x2

    def winv(i, u0, u1, u2):
        w0, w1, w2 = W[i]
        t = -(w1 * u1 + w2 * u2)
        cc = u0 + t / (1.0 + w0)
        ie = IE[i]
        return (w0 * u0 + t) * ie, (u1 - cc * w1) * ie, (u2 - cc * w2) * ie

    def winv2(i, u0, u1, u2):
        w0, w1, w2 = W[i]
        p = w0 * u0 - w1 * u1 - w2 * u2
        ie2 = IE[i] * IE[i]
        return ((2.0 * w0 * p - u0) * ie2, (u1 - 2.0 * w1 * p) * ie2,
                (u2 - 2.0 * w2 * p) * ie2)

    def mlin(i, d0, d1, d2):
        b = 6 * i
        return (k[i] * (d0, d1, d2)[i], G[b] * d0 + G[b + 1] * d1 + G[b + 2] * d2,
                G[b + 3] * d0 + G[b + 4] * d1 + G[b + 5] * d2)

    def mt(i, t0, t1, t2, acc):
        b = 6 * i
        acc[0] += G[b] * t1 + G[b + 3] * t2
        acc[1] += G[b + 1] * t1 + G[b + 4] * t2
        acc[2] += G[b + 2] * t1 + G[b + 5] * t2
        acc[i] += k[i] * t0

    def direction(what, whatl):
        T = []
        rhs = [-rd[0], -rd[1], -rd[2]]
        for i in range(3):
            a0, a1, a2 = winv(i, *what[i])
            c0, c1, c2 = winv2(i, *rp[i])
            t = (a0 + c0, a1 + c1, a2 + c2)
            T.append(t)
            mt(i, *t, rhs)
        Tl = []
        for r_ in range(L):
            j, sg, off = lin[r_]
            t = SDL[r_] * whatl[r_] + DL[r_] * rpl[r_]
            Tl.append(t)
            rhs[j] += sg * t
        d = solve(*rhs)
        # one refinement step on M^T dz = rd
        e = list(rd)
        for i in range(3):
            q = winv2(i, *mlin(i, *d))
            t = T[i]
            mt(i, q[0] - t[0], q[1] - t[1], q[2] - t[2], e)
        for r_ in range(L):
            j, sg, off = lin[r_]
            e[j] += sg * (DL[r_] * sg * d[j] - Tl[r_])
        c = solve(*e)
        d = (d[0] - c[0], d[1] - c[1], d[2] - c[2])
        dS, dZ = [], []
        for i in range(3):
            m0, m1, m2 = mlin(i, *d)
            r0, r1, r2 = rp[i]
            dS.append((m0 - r0, m1 - r1, m2 - r2))
            q0, q1, q2 = winv2(i, m0, m1, m2)
            t = T[i]
            dZ.append((t[0] - q0, t[1] - q1, t[2] - q2))
        dSl, dZl = [], []
        for r_ in range(L):
            j, sg, off = lin[r_]
            m = sg * d[j]
            dSl.append(m - rpl[r_])
            dZl.append(Tl[r_] - DL[r_] * m)
        return d, dS, dZ, dSl, dZl

    def steplen(dS, dZ, dSl, dZl):
        alpha = 1.0
        for i in range(3):
            alpha = min(alpha, _soc_step(SCALAR, *S[i], *dS[i]),
                        _soc_step(SCALAR, *Z[i], *dZ[i]))
        for r_ in range(L):
            if dSl[r_] < 0.0:
                alpha = min(alpha, -Sl[r_] / dSl[r_])
            if dZl[r_] < 0.0:
                alpha = min(alpha, -Zl[r_] / dZl[r_])
        return alpha

    d, dS, dZ, dSl, dZl = direction([(-a, -b, -c) for a, b, c in LAM], [-v for v in LAML])
    aa = steplen(dS, dZ, dSl, dZl)
    gap_a = 0.0
    for i in range(3):
        s, z, ds, dz = S[i], Z[i], dS[i], dZ[i]
        gap_a += ((s[0] + aa * ds[0]) * (z[0] + aa * dz[0])
                  + (s[1] + aa * ds[1]) * (z[1] + aa * dz[1])
                  + (s[2] + aa * ds[2]) * (z[2] + aa * dz[2]))
    for r_ in range(L):
        gap_a += (Sl[r_] + aa * dSl[r_]) * (Zl[r_] + aa * dZl[r_])
    sig = gap_a / gap
    smu = min(max(sig * sig * sig, 0.0), 1.0) * mu
    what = []
    for i in range(3):
        q0, q1, q2 = winv(i, *dS[i])
        l0, l1, l2 = LAM[i]
        p0, p1, p2 = -l0 - q0, -l1 - q1, -l2 - q2
        d0 = smu - (l0 * l0 + l1 * l1 + l2 * l2) - (q0 * p0 + q1 * p1 + q2 * p2)
        d1 = -2.0 * l0 * l1 - (q0 * p1 + p0 * q1)
        d2 = -2.0 * l0 * l2 - (q0 * p2 + p0 * q2)
        v0 = (l0 * d0 - l1 * d1 - l2 * d2) / (l0 * l0 - l1 * l1 - l2 * l2)
        what.append((v0, (d1 - v0 * l1) / l0, (d2 - v0 * l2) / l0))
    whatl = []
    for r_ in range(L):
        q = SDL[r_] * dSl[r_]
        lm = LAML[r_]
        whatl.append((smu - lm * lm + q * (lm + q)) / lm)
    d, dS, dZ, dSl, dZl = direction(what, whatl)
    a = min(1.0, 0.99 * steplen(dS, dZ, dSl, dZl))
    x = [x[0] + a * d[0], x[1] + a * d[1], x[2] + a * d[2]]
    S = [[s[0] + a * ds[0], s[1] + a * ds[1], s[2] + a * ds[2]] for s, ds in zip(S, dS)]
    Z = [[z[0] + a * dz[0], z[1] + a * dz[1], z[2] + a * dz[2]] for z, dz in zip(Z, dZ)]
    Sl = [v + a * dv for v, dv in zip(Sl, dSl)]
    Zl = [v + a * dv for v, dv in zip(Zl, dZl)]
    return x, S, Z, Sl, Zl
