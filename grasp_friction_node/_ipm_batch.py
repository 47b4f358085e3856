"""
The interior point of :func:`._socp.ipm` for a batch, on stacked arrays.

One grasp's :func:`._socp.ipm` runs on Python floats. Run on ``(B,)`` components, as a
batch did until session 17, each of its scalar formulas is one numpy call per component:
~1 500 calls per iteration for ``n = 4`` variables and six rows, whose fixed cost (~1 µs
each) dominated the best efforts' ratio steps (~2 ms per iteration on 300 members). Here
the same method runs on stacked arrays, every cone (and every row) in one call: the same
start, the same Nesterov-Todd scaling, the same Mehrotra predictor-corrector with one
step of iterative refinement, the same stopping rules and bookkeeping, so the iterates
agree to rounding. (A batch of one member runs in floats by these rules instead:
:func:`._socp._ipm_one`.)

Layout (members last, so a component is a contiguous row): the cones' matrices ``M``
``(3, 3, n, B)`` (rows ``a_i``, ``B_i0``, ``B_i1``) and constants ``m`` ``(3, 3, B)``, the
linear rows ``D`` ``(L, n, B)`` and ``d`` ``(L, B)``; the state ``x`` ``(n, B)``, the cone
slacks and multipliers ``S``, ``Z`` ``(3, 3, B)``, the rows' ``Sl``, ``Zl`` ``(L, B)``.

"""

# (the Cholesky helpers of one grasp's interior point, written for components, take
# the rows of stacked arrays as they are; _socp imports this module too)
from grasp_friction_node import _socp
import numpy as np

#: The interior point stops a member whose error has not improved for this many
#: iterations once it is below ``STALL_ERR``: rounding has taken over. (One grasp then
#: returns its best iterate; for what a batch member returns see :func:`ipm`.)
STALL, STALL_ERR = 3, 1e-9

_J = np.array([1.0, -1.0, -1.0])[None, :, None]


def _stack(c, B):
    """Stack nested components (floats or ``(B,)`` arrays) into a float array ``(..., B)``."""
    if isinstance(c, (list, tuple)):
        return np.stack([_stack(v, B) for v in c])
    return np.broadcast_to(np.asarray(c, dtype=float), (B,))


def _size(c):
    """Return the batch size of nested components (1 where every one is a float)."""
    if isinstance(c, (list, tuple)):
        return max((_size(v) for v in c), default=1)
    return int(np.size(c))


def members(prob, x0):
    """Return the number of members of a batch's problem and start."""
    return max(_size(x0), _size([prob.a, prob.al, prob.B, prob.be, prob.D, prob.de]))


class _Data:
    """A :class:`._socp.ConicProblem` stacked: ``M``, ``m``, ``D``, ``d``, ``c``, ``C``."""

    __slots__ = ('M', 'm', 'D', 'd', 'c', 'C', 'mnorm', 'cnorm')

    def __init__(self, M, m, D, d, c, C, mnorm, cnorm):
        self.M, self.m, self.D, self.d, self.c, self.C = M, m, D, d, c, C
        self.mnorm, self.cnorm = mnorm, cnorm

    @classmethod
    def of(cls, prob, B):
        a = _stack(prob.a, B)                       # (3, n, B)
        Bm = _stack(prob.B, B)                      # (3, 2, n, B)
        M = np.concatenate([a[:, None], Bm], axis=1)
        m = np.concatenate([_stack(prob.al, B)[:, None], _stack(prob.be, B)], axis=1)
        n = len(prob.c)
        # (a problem may have no linear rows at all)
        D = _stack(prob.D, B) if prob.D else np.zeros((0, n, B))
        d = _stack(prob.de, B) if prob.D else np.zeros((0, B))
        c = np.array(prob.c, dtype=float)
        # C_i = a a^T - B^T B, the fixed part of the cone's block of the normal matrix
        C = np.einsum('irpb,irqb->ipqb', M * _J[..., None], M)
        mnorm = np.maximum(1.0, np.maximum(np.abs(m).max(axis=(0, 1)),
                                           np.abs(d).max(axis=0, initial=0.0)))
        return cls(M, m, D, d, c, C, mnorm, max(1.0, float(np.abs(c).max())))

    def take(self, keep):
        return _Data(self.M[..., keep], self.m[..., keep], self.D[..., keep],
                     self.d[..., keep], self.c, self.C[..., keep], self.mnorm[keep],
                     self.cnorm)


def _mx(M, x):
    """``M x`` for the cones ``(3, 3, n, B)`` or rows ``(L, n, B)`` and ``x`` ``(n, B)``."""
    return np.einsum('...jb,jb->...b', M, x)


def _residuals(P, x, S, Z, Sl, Zl):
    """Residuals ``rp``, ``rpl``, ``rd``, the gap and the relative KKT error (as ``_socp``)."""
    rp = S - (P.m + _mx(P.M, x))
    rpl = Sl - (P.d + _mx(P.D, x))
    rd = (P.c[:, None] - np.einsum('irjb,irb->jb', P.M, Z)
          - np.einsum('rjb,rb->jb', P.D, Zl))
    gap = (S * Z).sum(axis=(0, 1)) + (Sl * Zl).sum(axis=0)
    pobj = P.c @ x
    xnorm = np.maximum(1.0, np.abs(x).max(axis=0))
    err_p = np.maximum(np.abs(rp).max(axis=(0, 1)), np.abs(rpl).max(axis=0, initial=0.0))
    err_d = np.abs(rd).max(axis=0)
    err = np.maximum(np.maximum(gap / np.maximum(1.0, np.abs(pobj)),
                                err_p / (P.mnorm * xnorm)), err_d / P.cnorm)
    return rp, rpl, rd, gap, err


def _farkas(P, Z, Zl, rd):
    """Members whose multipliers are a Farkas ray (see :func:`._socp._farkas`)."""
    bz = (P.m * Z).sum(axis=(0, 1)) + (P.d * Zl).sum(axis=0)
    atz = np.abs(P.c[:, None] - rd).max(axis=0)
    return (bz < 0.0) & (atz <= 1e-7 * -bz)


def _jdot(u, v):
    """Lorentz product ``u_0 v_0 - u_1 v_1 - u_2 v_2`` over axis 1 of ``(3, 3, B)``."""
    return u[:, 0] * v[:, 0] - u[:, 1] * v[:, 1] - u[:, 2] * v[:, 2]


def _soc_step(u, d):
    """Largest ``alpha`` with ``u + alpha d`` in each cone (``u`` interior), ``(3, B)``."""
    a = _jdot(d, d)
    b = _jdot(u, d)
    c = _jdot(u, u)
    disc = b * b - a * c
    hit = (a < 0) | ((b < 0) & (disc >= 0))
    alpha = c / (np.sqrt(np.maximum(disc, 0.0)) - b)
    return np.where(hit & (alpha >= 0), alpha, np.inf)


def _step(P, state, resid):
    """One Mehrotra predictor-corrector step (as :func:`._socp._ipm_step`); the new state."""
    x, S, Z, Sl, Zl = state
    M, D = P.M, P.D
    n, L = x.shape[0], Sl.shape[0]
    rp, rpl, rd, gap, _ = resid
    mu = gap / (3 + L)
    # Nesterov-Todd scaling per cone: unit w, factor eta, lam = W^-1 s = W z
    ss = np.sqrt(_jdot(S, S))
    zs = np.sqrt(_jdot(Z, Z))
    a = S / ss[:, None]
    b = Z / zs[:, None]
    gam2 = 2.0 * np.sqrt((1.0 + (a * b).sum(axis=1)) * 0.5)
    w = np.stack([a[:, 0] + b[:, 0], a[:, 1] - b[:, 1], a[:, 2] - b[:, 2]], 1) / gam2[:, None]
    w0, w1, w2 = w[:, 0], w[:, 1], w[:, 2]
    eta = np.sqrt(ss / zs)
    ie, ie2 = 1.0 / eta, 1.0 / (eta * eta)
    t = w1 * Z[:, 1] + w2 * Z[:, 2]
    cc = Z[:, 0] + t / (1.0 + w0)
    lam = eta[:, None] * np.stack([w0 * Z[:, 0] + t, Z[:, 1] + cc * w1, Z[:, 2] + cc * w2], 1)
    # the normal matrix: sum (2 v v^T - C) / eta^2 over the cones, v = M^T J w; the rows
    v = np.einsum('irjb,irb->ijb', M, w * _J)
    H = (np.einsum('ipb,iqb->pqb', v * (2.0 * ie2)[:, None], v)
         - np.einsum('ipqb,ib->pqb', P.C, ie2))
    laml = np.sqrt(Sl * Zl)
    dl = Zl / Sl
    sdl = np.sqrt(dl)
    H = H + np.einsum('rpb,rqb->pqb', D * dl[:, None], D)
    reg = np.abs(np.einsum('ppb->pb', H)).max(axis=0)
    for p in range(n):
        # keeps the factorisation defined on degenerate members
        H[p, p] = H[p, p] + (1e-13 * reg + 1e-300)
    Lc = _socp._chol(H, n, _socp.BATCH)

    def winv(u):
        t_ = -(w1 * u[:, 1] + w2 * u[:, 2])
        c_ = u[:, 0] + t_ / (1.0 + w0)
        return np.stack([w0 * u[:, 0] + t_, u[:, 1] - c_ * w1, u[:, 2] - c_ * w2],
                        1) * ie[:, None]

    def winv2(u):
        p_ = w0 * u[:, 0] - w1 * u[:, 1] - w2 * u[:, 2]
        return np.stack([2.0 * w0 * p_ - u[:, 0], u[:, 1] - 2.0 * w1 * p_,
                         u[:, 2] - 2.0 * w2 * p_], 1) * ie2[:, None]

    w2rp = winv2(rp)
    drpl = dl * rpl

    def direction(what, whatl):
        T = winv(what) + w2rp
        Tl = sdl * whatl + drpl
        rhs = -rd + np.einsum('irjb,irb->jb', M, T) + np.einsum('rjb,rb->jb', D, Tl)
        dx = np.stack(_socp._chol_solve(Lc, rhs, n))
        # one step of iterative refinement on M^T dz = rd
        Mdx = _mx(M, dx)
        Ddx = _mx(D, dx)
        e = (rd - np.einsum('irjb,irb->jb', M, T - winv2(Mdx))
             - np.einsum('rjb,rb->jb', D, Tl - dl * Ddx))
        dx = dx - np.stack(_socp._chol_solve(Lc, e, n))
        Mdx = _mx(M, dx)
        Ddx = _mx(D, dx)
        return dx, Mdx - rp, T - winv2(Mdx), Ddx - rpl, Tl - dl * Ddx

    def steplen(dS, dZ, dSl, dZl):
        alpha = np.minimum(_soc_step(S, dS).min(axis=0), _soc_step(Z, dZ).min(axis=0))
        with_l = np.minimum(np.where(dSl < 0, -Sl / dSl, np.inf),
                            np.where(dZl < 0, -Zl / dZl, np.inf)).min(axis=0, initial=np.inf)
        return np.minimum(np.minimum(alpha, with_l), 1.0)

    # predictor: d = -lam o lam, so lam \ d = -lam
    dx, dS, dZ, dSl, dZl = direction(-lam, -laml)
    aa = steplen(dS, dZ, dSl, dZl)
    gap_a = (((S + aa * dS) * (Z + aa * dZ)).sum(axis=(0, 1))
             + ((Sl + aa * dSl) * (Zl + aa * dZl)).sum(axis=0))
    sig = gap_a / gap
    smu = np.minimum(np.maximum(sig * sig * sig, 0.0), 1.0) * mu
    # corrector: d = -lam o lam - (W^-1 ds_a) o (W dz_a) + sigma mu e, W dz_a = -lam - W^-1 ds_a
    q = winv(dS)
    p = -lam - q
    l0, l1, l2 = lam[:, 0], lam[:, 1], lam[:, 2]
    d0 = smu - (lam * lam).sum(axis=1) - (q * p).sum(axis=1)
    d1 = -2.0 * l0 * l1 - (q[:, 0] * p[:, 1] + p[:, 0] * q[:, 1])
    d2 = -2.0 * l0 * l2 - (q[:, 0] * p[:, 2] + p[:, 0] * q[:, 2])
    v0 = (l0 * d0 - l1 * d1 - l2 * d2) / (l0 * l0 - l1 * l1 - l2 * l2)     # lam \ d
    what = np.stack([v0, (d1 - v0 * l1) / l0, (d2 - v0 * l2) / l0], 1)
    ql = sdl * dSl
    whatl = (smu - laml * laml + ql * (laml + ql)) / laml
    dx, dS, dZ, dSl, dZl = direction(what, whatl)
    alpha = np.minimum(1.0, 0.99 * steplen(dS, dZ, dSl, dZl))
    return x + alpha * dx, S + alpha * dS, Z + alpha * dZ, Sl + alpha * dSl, Zl + alpha * dZl


def ipm(prob, x0, tol, max_iter, B=None):
    """
    :func:`._socp.ipm` for a batch: the same arguments and returns (components).

    Members that converge (or break down, or whose multipliers are a Farkas ray, or that
    stall) are frozen; once more than a quarter of the working set is, it is compacted.
    Each member's best iterate is kept; a member returns its last iterate, except one
    whose last step improved on its best, which returns its best (see :func:`._socp.ipm`).
    ``B``: the number of members, if the caller has it.
    """
    B = members(prob, x0) if B is None else B
    P = _Data.of(prob, B)
    x = _stack(list(x0), B).copy()
    S = P.m + _mx(P.M, x)
    Sl = P.d + _mx(P.D, x)
    # start: s pushed into the cones; z = unit points of the cones
    shift = np.maximum(1.0, np.maximum(
        (np.sqrt(S[:, 1] ** 2 + S[:, 2] ** 2) - S[:, 0] + 1.0).max(axis=0),
        (1.0 - Sl).max(axis=0, initial=-np.inf)))
    S[:, 0] += shift
    Sl = Sl + shift
    Z = np.zeros_like(S)
    Z[:, 0] = 1.0
    Zl = np.ones_like(Sl)
    full = [x, S, Z, Sl, Zl]
    best = [v.copy() for v in full]
    cur = full
    iters = np.zeros(B, int)
    idx = np.arange(B)                  # members still iterating (compacted)
    sub = P
    berr = np.full(B, np.inf)
    since = np.zeros(B, int)
    with np.errstate(all='ignore'):
        for _ in range(max_iter):
            resid = _residuals(sub, *cur)
            err = resid[4]
            imp = err < berr[idx]
            if imp.any():
                j = idx[imp]
                for bv, cv in zip(best, cur):
                    bv[..., j] = cv[..., imp]
                berr[j] = err[imp]
            since[idx] = np.where(imp, 0, since[idx] + 1)
            stalled = (since[idx] >= STALL) & (berr[idx] <= STALL_ERR)
            fin = ((err <= tol) | ~np.isfinite(err) | _farkas(sub, cur[2], cur[4], resid[2])
                   | stalled)
            if fin.all():
                break
            if fin.mean() > 0.25:
                # drop the converged members from the working set
                for fv, cv in zip(full, cur):
                    fv[..., idx] = cv
                keep = ~fin
                idx = idx[keep]
                sub = sub.take(keep)
                cur = [v[..., keep] for v in cur]
                resid = tuple(v[..., keep] for v in resid)
                fin = fin[keep]
            iters[idx] += ~fin
            new = _step(sub, cur, resid)
            ok = ~fin
            for v in new:
                ok &= np.isfinite(v).reshape(-1, ok.size).all(axis=0)
            cur = [np.where(ok, a, b) for a, b in zip(new, cur)]
        for fv, cv in zip(full, cur):
            fv[..., idx] = cv
        err = _residuals(P, *full)[4]
    last = err < berr
    keep = ~last
    for bv, fv in zip(best, full):
        bv[..., keep] = fv[..., keep]
    x, S, Z, Sl, Zl = best
    return (list(x), [list(z) for z in Z], list(Zl), list(Sl), np.where(last, berr, err),
            iters)
