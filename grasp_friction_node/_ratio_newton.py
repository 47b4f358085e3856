"""
Newton polish and certificate of the ratio problem for a batch, every pattern in one system.

The ratio problem (best efforts, ``required_mu``) in ``x = (N, rho)``::

    min rho  s.t.  c_i(x) = |g_i + G_i N| - rho w_i N_i <= 0,  lo <= N <= hi.

:func:`grasp_friction_node._socp.newton` solves it pattern by pattern: a batch is split
into groups, and each group pays the same fixed cost per step (a few hundred small array
operations), which dominated a batch of best efforts. Here each member carries its active
set as masks: a constraint that is not active gets a dummy row (its multiplier pinned at
zero), so every member, whatever its pattern, runs in one ``(13, 13)`` Lagrange-Newton
system (4 variables, 3 cones, 6 limit rows), and several candidate patterns per member run
side by side as extra rows of the batch.

The same code certifies an infimum at an unbounded squeeze (``s = 0`` in the ratio
iteration's ``N = y / s``): there ``g = 0``, the largest ``y_e`` is fixed at one by a lower
limit, and the multiplier of ``s >= 0`` must be positive (:func:`sigma`).

Arrays: ``g`` ``(B, 3, 2)``, ``G`` ``(B, 3, 2, 3)``, ``w``, ``lo``, ``hi`` ``(B, 3)``,
``x`` ``(B, 4)``; masks ``S`` ``(B, 3)`` (cones on their surfaces) and ``L`` ``(B, 6)``
(rows ``2 i``: ``N_i`` at ``lo_i``, ``2 i + 1``: at ``hi_i``). The certificate repeats
:func:`grasp_friction_node._socp.certify` (kind ``'ratio'``) on these arrays; a member it
does not pass is left to the caller, so this module decides speed only.

"""

import numpy as np

#: Relative tolerance of the certificate (as :func:`._socp.certify`).
TOL = 1e-9
#: Newton steps per polish.
STEPS = 10
#: Second-order test of a strict minimum (as :func:`._socp.strict_minimum`).
STRICT_TOL = 1e-7

_C = np.array([0.0, 0.0, 0.0, 1.0])
# the limit rows' gradients: -e_i (lower), +e_i (upper), in (N, rho)
_A = np.zeros((6, 4))
for _i in range(3):
    _A[2 * _i, _i] = -1.0
    _A[2 * _i + 1, _i] = 1.0


def stack(cones):
    """``(g, G, w, lo, hi)`` arrays of a batch of :class:`._socp.Cones` (``B`` members)."""
    B = np.broadcast(*[v for gi in cones.g for v in gi]).shape

    def col(v):
        return np.broadcast_to(np.asarray(v, dtype=float), B)
    g = np.stack([np.stack([col(v) for v in gi], -1) for gi in cones.g], -2)
    G = np.stack([np.stack([np.stack([col(v) for v in Ga], -1) for Ga in Gi], -2)
                  for Gi in cones.G], -3)
    w, lo, hi = (np.stack([col(v) for v in c], -1) for c in (cones.w, cones.lo, cones.hi))
    return g, G, w, lo, hi


def _evaluate(g, G, w, lo, hi, x, S, L):
    """Residuals ``(B, 9)``, masked rows ``R`` ``(B, 9, 4)``, surface data at ``x``."""
    N, rho = x[:, :3], x[:, 3]
    f = g + np.einsum('biaj,bj->bia', G, N)
    r = np.sqrt(f[..., 0] ** 2 + f[..., 1] ** 2)
    u = f / r[..., None]
    wN = w * N
    R = np.zeros((len(x), 9, 4))
    R[:, :3, :3] = np.einsum('biaj,bia->bij', G, u)
    R[:, [0, 1, 2], [0, 1, 2]] -= rho[:, None] * w
    R[:, :3, 3] = -wN
    R[:, 3:] = _A
    res = np.empty((len(x), 9))
    res[:, :3] = r - rho[:, None] * wN
    res[:, 3::2] = lo - N
    res[:, 4::2] = N - hi
    act = np.concatenate([S, L], axis=1)
    R = np.where(act[..., None], R, 0.0)
    q = np.stack([-u[..., 1], u[..., 0]], -1)
    qG = np.einsum('biaj,bia->bij', G, q)
    return res, R, act, (f, r, u, qG)


def _hessian(w, surf, lam, S):
    """Hessian of the Lagrangian ``(B, 4, 4)`` (surface multipliers ``lam`` ``(B, 3)``)."""
    f, r, u, qG = surf
    with np.errstate(all='ignore'):
        t = np.where(S, lam / r, 0.0)
    B = len(lam)
    H = np.zeros((B, 4, 4))
    q = np.where(S[..., None], qG, 0.0)
    H[:, :3, :3] = np.einsum('bi,bij,bik->bjk', t, q, q)
    lw = np.where(S, lam * w, 0.0)
    H[:, [0, 1, 2], 3] -= lw
    H[:, 3, [0, 1, 2]] -= lw
    return H


def _solve(K, rhs):
    """Batched solve; members with a singular or non-finite system get NaN."""
    bad = ~(np.isfinite(K).all(axis=(1, 2)) & np.isfinite(rhs).all(axis=1))
    K = np.where(bad[:, None, None], np.eye(K.shape[1]), K)
    rhs = np.where(bad[:, None], 0.0, rhs)
    try:
        sol = np.linalg.solve(K, rhs[..., None])[..., 0]
    except np.linalg.LinAlgError:       # an exactly singular member: NaN for it alone
        bad |= np.linalg.det(K) == 0.0
        K = np.where(bad[:, None, None], np.eye(K.shape[1]), K)
        sol = np.linalg.solve(K, rhs[..., None])[..., 0]
    sol[bad] = np.nan
    return sol


def multipliers(R, act):
    """Least-squares multipliers ``(B, m)`` with ``c + R^T lam = 0`` on the active rows."""
    gram = R @ R.transpose(0, 2, 1) + np.where(act, 0.0, 1.0)[:, :, None] * np.eye(R.shape[1])
    return -_solve(gram, R @ _C)


def _rows(L):
    """Return the rows in use: the three cones and the limits active for some member."""
    return np.r_[0:3, 3 + np.flatnonzero(L.any(axis=0))]


def newton(g, G, w, lo, hi, x, S, L, steps=STEPS):
    """
    Lagrange-Newton on each member's active set: ``x`` after ``steps`` steps (or converged).

    Solves ``[H R^T; R 0] [dx; lam+] = [-c; -res]`` per member, ``H`` the Hessian of the
    Lagrangian at the current multipliers (least squares at the start); inactive rows are
    ``lam+ = 0``. Diverging members become NaN or fail the certificate.

    """
    x = np.array(x, dtype=float)
    B = len(x)
    lam = None
    keep = _rows(L)
    m = keep.size
    for _ in range(steps):
        with np.errstate(all='ignore'):
            res, R, act, surf = _evaluate(g, G, w, lo, hi, x, S, L)
            res, R, act = res[:, keep], R[:, keep], act[:, keep]
            if lam is None:
                lam = multipliers(R, act)
            K = np.zeros((B, 4 + m, 4 + m))
            K[:, :4, :4] = _hessian(w, surf, lam[:, :3], S)
            K[:, 4:, :4] = R
            K[:, :4, 4:] = R.transpose(0, 2, 1)
            K[:, 4:, 4:] = (~act)[:, :, None] * np.eye(m)
            rhs = np.empty((B, 4 + m))
            rhs[:, :4] = -_C
            rhs[:, 4:] = np.where(act, -res, 0.0)
            sol = _solve(K, rhs)
            x = x + sol[:, :4]
            lam = sol[:, 4:]
            scale = np.maximum(1.0, np.abs(x).max(axis=1))
            if not np.any(np.abs(sol[:, :4]).max(axis=1) > 1e-13 * scale):
                break
    return x


def certify(g, G, w, lo, hi, x, S, L, tol=TOL):
    """
    KKT certificate of ``x`` on its active set, as :func:`._socp.certify`.

    Returns ``(ok, lam, surf, R, act)``: the verdict, the least-squares multipliers
    ``(B, m)`` of the rows in use (the cones first), and the evaluation at ``x`` (for
    :func:`sigma` and :func:`strict`).

    Active rows hold, the others too, multipliers are non-negative, ``c + R^T lam = 0``
    (the force components relative to ``1 / |N|``, as the ratio's multipliers scale), and
    active surfaces have ``|f_i|`` well away from zero; all within ``tol``.

    """
    with np.errstate(all='ignore'):
        res, R, act, surf = _evaluate(g, G, w, lo, hi, x, S, L)
        scale = np.maximum(1.0, np.abs(x[:, :3]).max(axis=1))
        ptol = tol * scale
        ok = np.isfinite(x).all(axis=1)
        ok &= (np.where(act, np.abs(res), 0.0) <= ptol[:, None]).all(axis=1)
        ok &= (np.where(act, -np.inf, res) <= ptol[:, None]).all(axis=1)
        keep = _rows(L)
        R, act = R[:, keep], act[:, keep]
        lam = multipliers(R, act)
        ok &= np.isfinite(lam).all(axis=1)
        # multipliers relative to 1 / |N| (as the stationarity rows below and one grasp's)
        ok &= (np.where(act, lam, 0.0) * scale[:, None] >= -tol).all(axis=1)
        v = _C + np.einsum('bk,bkj->bj', lam, R)
        v[:, :3] *= scale[:, None]
        ok &= (np.abs(v) <= tol).all(axis=1)
        ok &= (np.where(S, surf[1], np.inf) > 1e-7 * scale[:, None]).all(axis=1)
    return ok, lam, surf, R, act


def sigma(g0, lam, u, S):
    """
    Multiplier of ``s >= 0`` at an ``s = 0`` point: ``sum_k lam_k g0_k . u_k`` over surfaces.

    ``g0`` is the load's friction ``(B, 3, 2)``, ``u`` the unit friction directions at the
    point (``surf[2]`` of :func:`certify`): the derivative of each active constraint in
    ``s`` at ``s = 0``. Returns ``(sigma, scale)`` with ``scale = sum_k |lam_k| |g0_k|``,
    its largest possible magnitude (for a test that does not depend on the load's size).
    """
    with np.errstate(all='ignore'):
        lk = np.where(S, lam[:, :3], 0.0)
        sig = (lk * np.einsum('bia,bia->bi', g0, u)).sum(axis=1)
        scale = (np.abs(lk) * np.hypot(g0[..., 0], g0[..., 1])).sum(axis=1)
    return sig, scale


def strict(w, R, act, lam, surf, S):
    """
    Whether certified points are strict minima (as :func:`._socp.strict_minimum`).

    Every active multiplier above ``STRICT_TOL``, the active rows independent, and the
    Hessian of the Lagrangian positive definite on their null space (least eigenvalue above
    ``STRICT_TOL`` times its largest entry): the minimiser of the worst ratio is unique.

    """
    with np.errstate(all='ignore'):
        ok = (np.where(act, lam, np.inf) > STRICT_TOL).all(axis=1)
        sv, vt = np.linalg.svd(R)[1:]
        big = sv[:, :1]
        keep = np.zeros((len(R), 4), bool)
        keep[:, :sv.shape[1]] = sv > 1e-9 * big
        ok &= keep.sum(axis=1) == act.sum(axis=1)
        # projector on the null space of the active rows
        Vr = vt * keep[..., None]
        P = np.eye(4) - Vr.transpose(0, 2, 1) @ Vr
        H = _hessian(w, surf, lam[:, :3], S)
        c = np.maximum(1.0, np.abs(H).max(axis=(1, 2)))[:, None, None]
        M = P @ (0.5 * (H + H.transpose(0, 2, 1))) @ P + (np.eye(4) - P) * c
        ok &= np.linalg.eigvalsh(M)[:, 0] > STRICT_TOL * c[:, 0, 0]
    return ok


def masks(codes, bits):
    """Masks ``S`` ``(B, 3)`` and ``L`` ``(B, 6)`` of pattern codes; ``bits`` maps elements."""
    S = np.stack([(codes & bits[('s', i)]) > 0 for i in range(3)], -1)
    L = np.stack([(codes & bits[(t, i)]) > 0 for i in range(3) for t in ('l', 'u')], -1)
    return S, L


def codes_of(S, L, bits):
    """Pattern codes of masks (the inverse of :func:`masks`)."""
    out = np.zeros(len(S), np.int64)
    for i in range(3):
        out += np.where(S[:, i], bits[('s', i)], 0)
        out += np.where(L[:, 2 * i], bits[('l', i)], 0)
        out += np.where(L[:, 2 * i + 1], bits[('u', i)], 0)
    return out


def strict_at(cones, codes, N, rho, bits):
    """
    Whether ``(N, rho)`` with active sets ``codes`` are certified strict minima (arrays).

    ``cones`` is a batch of :class:`._socp.Cones` (the weights ``w`` of the ratio), ``N``
    ``(B, 3)``, ``rho`` ``(B,)``; ``bits`` maps pattern elements to their code bits.
    """
    g, G, w, lo, hi = stack(cones)
    S, L = masks(codes, bits)
    x = np.concatenate([N, rho[:, None]], axis=1)
    ok, lam, surf, R, act = certify(g, G, w, lo, hi, x, S, L)
    return ok & strict(w, R, act, lam, surf, S)
