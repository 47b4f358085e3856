"""
Cold ``min sum N`` for a batch: the walk's Newton steps and a lean interior point, on arrays.

The batch counterpart of :func:`grasp_friction_node._walk.cold_sum`. Chunk by chunk (cache
sized):

1. Newton on the vertex (all three faces ``|g_i + G_i N| = k_i N_i``) from the caller's
   start (the one-actuator point), a fixed number of capped steps; members that pass the
   certificate are done (about a third of random loads).
2. The rest: a few iterations of the lean interior point (the method of
   :mod:`grasp_friction_node._ipm3` on arrays, without force-limit rows) give a point near
   the optimum and each cone's activity. The likely pattern (the vertex where every cone
   is active, else the edge without the least active one) is tried by Newton from that
   point, then the other three. The members still uncertified get a second, longer run
   of the interior point (:data:`RETRY_IPM_STEPS`) and the same tries, where the
   first run's point is near feasible.
3. Every answer passes the certificate of :func:`grasp_friction_node._walk.certify` (KKT
   to ``1e-9`` relative, force limits included). Members that do not are left to the
   caller's general interior point, so this module decides speed only, never an answer.

The arithmetic repeats that of :func:`._walk.vertex`, :func:`._walk.edge`,
:func:`._walk.certify` and :mod:`._ipm3` on purpose: those run one grasp in Python floats
with early exits (the 1 kHz path, where a shared function would cost a call per step),
these run fixed step counts on arrays. (The one-grasp walk's early exit from a vertex and
its edge step bound, added in session 8, are not repeated here: the batch does not walk
from a vertex to an edge, its edges start from the interior point's point.)

Arrays: ``g`` ``(6, B)``, ``G`` ``(18, B)`` (``G_iaj`` at row ``6 i + 3 a + j``), ``k``,
``lo``, ``hi`` ``(3, B)``. Each step runs a fixed number of iterations on every member of
its subset (converged members make steps of rounding size; diverging ones fail the
certificate).

"""

import numpy as np

# the walk's step cap (relative to max(1, |N|)) and its test for dependent rows
from ._walk import SINGULAR, STEP_CAP

#: Members per chunk: the temporaries of one chunk stay in cache (the bench's feasible
#: members, 2 MiB of L2 cache: 0.375 s at 4096, 0.40-0.42 s at 8192, 0.44 s at 2048).
CHUNK = 4096
#: Newton steps per vertex or edge attempt.
NEWTON_STEPS = 7
#: Iterations of the lean interior point before the pattern is guessed.
IPM_STEPS = 5
#: Iterations of its second run, on the members the first leaves uncertified (more steps
#: are not better: near its optimum the uncorrected iteration loses accuracy again, and at
#: 20 steps it certified 61 of 430 such members, at 10 steps 429).
RETRY_IPM_STEPS = 10
#: ... for the members whose worst friction ratio at the first run's point is at most this
#: (on the bench's batch: 424 of the 430 feasible members left, 975 of 3 837 infeasible).
RETRY_RATIO = 2.0
#: Relative tolerance of the certificate (as :func:`._walk.certify`).
TOL = 1e-9
#: The faces of each pattern index: the vertex, then the edges of :data:`._walk.EDGES`.
PATTERNS = ((0, 1, 2), (0, 1), (0, 2), (1, 2))

_sqrt, _abs, _max, _min, _where = np.sqrt, np.abs, np.maximum, np.minimum, np.where


def solve(g, G, k, lo, hi, x0):
    """
    Certified cold ``min sum N`` where a vertex or an edge is the answer.

    Parameters
    ----------
    g, G, k, lo, hi : ndarray
        As in the module docstring (scaled problem).
    x0 : ndarray, shape (3, B)
        Start of the vertex Newton (the one-actuator point, or the friction-free guess).

    Returns
    -------
    N : ndarray, shape (3, B)
        The certified optimum (NaN where not certified).
    pattern : int ndarray, shape (B,)
        Index into :data:`PATTERNS` of the active faces, ``-1`` where not certified.
    iterations : int ndarray, shape (B,)
        Newton steps and interior-point iterations run on each member.

    """
    B = g.shape[1]
    N = np.full((3, B), np.nan)
    pattern = np.full(B, -1)
    its = np.full(B, NEWTON_STEPS)
    with np.errstate(all='ignore'):
        # 1. the vertex from the start, chunk by chunk
        for c in range(0, B, CHUNK):
            sl = slice(c, min(B, c + CHUNK))
            x = _vertex(g[:, sl], G[:, sl], k[:, sl], x0[:, sl])
            x, ok = _finish(g[:, sl], G[:, sl], k[:, sl], lo[:, sl], hi[:, sl], x, PATTERNS[0])
            N[:, sl] = np.where(ok, x, np.nan)
            pattern[sl][ok] = 0
        rest = np.flatnonzero(pattern < 0)
        if not rest.size:
            return N, pattern, its
        # 2-3. the rest: the interior point's point and pattern guess
        X = _from_ipm(g, G, k, lo, hi, rest, IPM_STEPS, N, pattern, its)
        # the few feasible members that its short run leaves too far for Newton (0.45 % of
        # the bench's batch, nearly all edges) get a longer run, which settles ~99 % of
        # them at a tenth of the general interior point's cost; not the infeasible ones
        # (the rest there), whose worst friction ratio at that point is mostly far above 1
        left = pattern[rest] < 0
        rest, X = rest[left], X[:, left]
        near = _worst_ratio(g[:, rest], G[:, rest], k[:, rest], X) <= RETRY_RATIO
        if near.any():
            _from_ipm(g, G, k, lo, hi, rest[near], RETRY_IPM_STEPS, N, pattern, its)
    return N, pattern, its


def _worst_ratio(g, G, k, N):
    """Return ``max_i |f_i(N)| / (k_i N_i)``, ``inf`` where a force is not positive."""
    q = np.zeros(N.shape[1])
    for i in range(3):
        b = 6 * i
        f0 = g[2 * i] + G[b] * N[0] + G[b + 1] * N[1] + G[b + 2] * N[2]
        f1 = g[2 * i + 1] + G[b + 3] * N[0] + G[b + 4] * N[1] + G[b + 5] * N[2]
        q = _max(q, _where(N[i] > 0.0, _sqrt(f0 * f0 + f1 * f1) / (k[i] * N[i]), np.inf))
    return q


def _from_ipm(g, G, k, lo, hi, rest, steps, N, pattern, its):
    """
    Run steps 2 and 3 of :func:`solve` on members ``rest`` (``N``, ``pattern``, ``its``).

    ``steps`` interior-point iterations, then Newton on the likely pattern, then on the
    others; the arrays are updated in place. Returns the interior point's point ``(3, m)``.
    """
    X = np.empty((3, rest.size))
    act = np.empty((3, rest.size))
    for c in range(0, rest.size, CHUNK):
        idx = rest[c:c + CHUNK]
        X[:, c:c + CHUNK], act[:, c:c + CHUNK] = _lean_ipm(g[:, idx], G[:, idx], k[:, idx],
                                                           steps)
    its[rest] += steps
    # the likely pattern first: the vertex where every cone is active, else the edge
    # without the least active cone (PATTERNS[3 - j] leaves out j); then the others
    guess = np.where((act > 0.5).all(axis=0), 0, 3 - np.argmin(act, axis=0))
    done = np.zeros(rest.size, bool)
    for r in range(4):
        want = (guess + r) % 4
        its[rest[~done]] += NEWTON_STEPS
        for p in range(4):
            sub = np.flatnonzero(~done & (want == p))
            if not sub.size:
                continue
            idx = rest[sub]
            gs, Gs, ks, S = g[:, idx], G[:, idx], k[:, idx], PATTERNS[p]
            xn = (_vertex(gs, Gs, ks, X[:, sub]) if p == 0
                  else _edge(gs, Gs, ks, S, X[:, sub]))
            xn, good = _finish(gs, Gs, ks, lo[:, idx], hi[:, idx], xn, S)
            N[:, idx[good]] = xn[:, good]
            pattern[idx[good]] = p
            done[sub[good]] = True
    return X


def _finish(g, G, k, lo, hi, x, S):
    """
    Certify ``x`` on the faces ``S``; where it passes, one more Newton step.

    The certificate allows residuals up to ``TOL``; from there one step leaves rounding
    errors only (quadratic convergence), as the one-grasp path's answers. The stepped
    point is kept where it passes the certificate too. Returns ``(x, ok)``.
    """
    ok = certify(g, G, k, lo, hi, x, S)
    if not ok.any():
        return x, ok
    idx = np.flatnonzero(ok)
    gs, Gs, ks = g[:, idx], G[:, idx], k[:, idx]
    xs = x[:, idx]
    x1 = _vertex(gs, Gs, ks, xs, 1) if len(S) == 3 else _edge(gs, Gs, ks, S, xs, 1)
    keep = certify(gs, Gs, ks, lo[:, idx], hi[:, idx], x1, S)
    x = x.copy()
    x[:, idx[keep]] = x1[:, keep]
    # and every cone to TOL of its own squeeze: the certificate's residuals are relative to
    # max(1, |N|), which near the feasibility boundary, at forces far below the load's
    # friction (N ~ 1e-3 scaled), let a vertex pass 2e-6 outside its cones (a review)
    ok[idx] &= _worst_ratio(gs, Gs, ks, x[:, idx]) <= 1.0 + TOL
    return x, ok


def _vertex(g, G, k, n, steps=NEWTON_STEPS, cap=STEP_CAP):
    """Newton on the three faces (the iteration of :func:`._walk.vertex`), capped steps."""
    n0, n1, n2 = n
    g0, g1, g2, g3, g4, g5 = g
    (A0, A1, A2, A3, A4, A5, B0, B1, B2, B3, B4, B5, C0, C1, C2, C3, C4, C5) = G
    k0, k1, k2 = k
    for _ in range(steps):
        f0 = g0 + A0 * n0 + A1 * n1 + A2 * n2
        f1 = g1 + A3 * n0 + A4 * n1 + A5 * n2
        f2 = g2 + B0 * n0 + B1 * n1 + B2 * n2
        f3 = g3 + B3 * n0 + B4 * n1 + B5 * n2
        f4 = g4 + C0 * n0 + C1 * n1 + C2 * n2
        f5 = g5 + C3 * n0 + C4 * n1 + C5 * n2
        ra = _sqrt(f0 * f0 + f1 * f1)
        rb = _sqrt(f2 * f2 + f3 * f3)
        rc = _sqrt(f4 * f4 + f5 * f5)
        u0, u1 = f0 / ra, f1 / ra
        v0, v1 = f2 / rb, f3 / rb
        w0, w1 = f4 / rc, f5 / rc
        a0, a1, a2 = A0 * u0 + A3 * u1 - k0, A1 * u0 + A4 * u1, A2 * u0 + A5 * u1
        b0, b1, b2 = B0 * v0 + B3 * v1, B1 * v0 + B4 * v1 - k1, B2 * v0 + B5 * v1
        c0, c1, c2 = C0 * w0 + C3 * w1, C1 * w0 + C4 * w1, C2 * w0 + C5 * w1 - k2
        ea, eb, ec = ra - k0 * n0, rb - k1 * n1, rc - k2 * n2
        m00 = b1 * c2 - b2 * c1
        m01 = b2 * c0 - b0 * c2
        m02 = b0 * c1 - b1 * c0
        m10 = c1 * a2 - c2 * a1
        m11 = c2 * a0 - c0 * a2
        m12 = c0 * a1 - c1 * a0
        m20 = a1 * b2 - a2 * b1
        m21 = a2 * b0 - a0 * b2
        m22 = a0 * b1 - a1 * b0
        idet = 1.0 / (a0 * m00 + a1 * m01 + a2 * m02)
        d0 = (m00 * ea + m10 * eb + m20 * ec) * idet
        d1 = (m01 * ea + m11 * eb + m21 * ec) * idet
        d2 = (m02 * ea + m12 * eb + m22 * ec) * idet
        size = _max(_max(1.0, _abs(n0)), _max(_abs(n1), _abs(n2)))
        sc = _min(1.0, cap * size / _max(_max(_abs(d0), _abs(d1)), _abs(d2)))
        n0 = n0 - d0 * sc
        n1 = n1 - d1 * sc
        n2 = n2 - d2 * sc
    return np.stack([n0, n1, n2])


def _edge(g, G, k, S, n, steps=NEWTON_STEPS, cap=STEP_CAP):
    """
    Newton on the faces ``S`` for the edge's lowest point (the iteration of :func:`._walk.edge`).

    Where a multiplier is still negative the convex model (``|lam|``) is used, as in the
    walk.
    """
    ia, ib = S
    ka, kb = k[ia], k[ib]
    ga0, ga1, gb0, gb1 = g[2 * ia], g[2 * ia + 1], g[2 * ib], g[2 * ib + 1]
    A0, A1, A2, A3, A4, A5 = G[6 * ia:6 * ia + 6]
    B0, B1, B2, B3, B4, B5 = G[6 * ib:6 * ib + 6]
    n0, n1, n2 = n
    la = lb = None
    for _ in range(steps):
        fa0 = ga0 + A0 * n0 + A1 * n1 + A2 * n2
        fa1 = ga1 + A3 * n0 + A4 * n1 + A5 * n2
        fb0 = gb0 + B0 * n0 + B1 * n1 + B2 * n2
        fb1 = gb1 + B3 * n0 + B4 * n1 + B5 * n2
        ra = _sqrt(fa0 * fa0 + fa1 * fa1)
        rb = _sqrt(fb0 * fb0 + fb1 * fb1)
        ua0, ua1 = fa0 / ra, fa1 / ra
        ub0, ub1 = fb0 / rb, fb1 / rb
        a = [A0 * ua0 + A3 * ua1, A1 * ua0 + A4 * ua1, A2 * ua0 + A5 * ua1]
        b = [B0 * ub0 + B3 * ub1, B1 * ub0 + B4 * ub1, B2 * ub0 + B5 * ub1]
        a[ia] = a[ia] - ka
        b[ib] = b[ib] - kb
        a0, a1, a2 = a
        b0, b1, b2 = b
        N = (n0, n1, n2)
        ea, eb = ra - ka * N[ia], rb - kb * N[ib]
        gaa = a0 * a0 + a1 * a1 + a2 * a2
        gab = a0 * b0 + a1 * b1 + a2 * b2
        gbb = b0 * b0 + b1 * b1 + b2 * b2
        idet = 1.0 / (gaa * gbb - gab * gab)
        if la is None:      # least-squares multipliers at the start
            ca, cb = a0 + a1 + a2, b0 + b1 + b2
            la = -(gbb * ca - gab * cb) * idet
            lb = -(gaa * cb - gab * ca) * idet
        # least-norm step back to the curve, plus a Newton step along it (z = a x b)
        ya = -(gbb * ea - gab * eb) * idet
        yb = -(gaa * eb - gab * ea) * idet
        p0, p1, p2 = a0 * ya + b0 * yb, a1 * ya + b1 * yb, a2 * ya + b2 * yb
        z0 = a1 * b2 - a2 * b1
        z1 = a2 * b0 - a0 * b2
        z2 = a0 * b1 - a1 * b0
        qa0, qa1, qa2 = A3 * ua0 - A0 * ua1, A4 * ua0 - A1 * ua1, A5 * ua0 - A2 * ua1
        qb0, qb1, qb2 = B3 * ub0 - B0 * ub1, B4 * ub0 - B1 * ub1, B5 * ub0 - B2 * ub1
        wa, wb = la / ra, lb / rb
        qaz = qa0 * z0 + qa1 * z1 + qa2 * z2
        qap = qa0 * p0 + qa1 * p1 + qa2 * p2
        qbz = qb0 * z0 + qb1 * z1 + qb2 * z2
        qbp = qb0 * p0 + qb1 * p1 + qb2 * p2
        zhz = wa * qaz * qaz + wb * qbz * qbz
        concave = ~(zhz > 0.0)
        wa, wb = _where(concave, _abs(wa), wa), _where(concave, _abs(wb), wb)
        zhz = wa * qaz * qaz + wb * qbz * qbz
        zhp = wa * qaz * qap + wb * qbz * qbp
        alpha = -(z0 + z1 + z2 + zhp) / zhz         # inf/NaN where zhz = 0: not certified
        d0, d1, d2 = p0 + alpha * z0, p1 + alpha * z1, p2 + alpha * z2
        size = _max(_max(1.0, _abs(n0)), _max(_abs(n1), _abs(n2)))
        sc = _min(1.0, cap * size / _max(_max(_abs(d0), _abs(d1)), _abs(d2)))
        d0, d1, d2 = d0 * sc, d1 * sc, d2 * sc
        # the multipliers of the model's stationarity
        ha = wa * (qap + alpha * qaz)
        hb = wb * (qbp + alpha * qbz)
        e0 = 1.0 + ha * qa0 + hb * qb0
        e1 = 1.0 + ha * qa1 + hb * qb1
        e2 = 1.0 + ha * qa2 + hb * qb2
        ca = a0 * e0 + a1 * e1 + a2 * e2
        cb = b0 * e0 + b1 * e1 + b2 * e2
        la = -(gbb * ca - gab * cb) * idet
        lb = -(gaa * cb - gab * ca) * idet
        n0 = n0 + d0
        n1 = n1 + d1
        n2 = n2 + d2
    return np.stack([n0, n1, n2])


def certify(g, G, k, lo, hi, N, S):
    """
    Check the KKT conditions of :func:`._walk.certify` on arrays, for the faces ``S``.

    The faces of ``S`` hold to ``TOL`` relative and are off their apex, every other face
    and every force limit holds, and the multipliers of ``1 + sum lam_i grad phi_i = 0``
    (least squares on an edge, whose stationarity is checked) are non-negative.

    Returns
    -------
    ndarray of bool, shape (B,)

    """
    n0, n1, n2 = N
    size = _max(_max(1.0, _abs(n0)), _max(_abs(n1), _abs(n2)))
    ptol = TOL * size
    ok = np.isfinite(n0) & np.isfinite(n1) & np.isfinite(n2)
    rows = []
    for i in range(3):
        b = 6 * i
        f0 = g[2 * i] + G[b] * n0 + G[b + 1] * n1 + G[b + 2] * n2
        f1 = g[2 * i + 1] + G[b + 3] * n0 + G[b + 4] * n1 + G[b + 5] * n2
        r = _sqrt(f0 * f0 + f1 * f1)
        v = r - k[i] * N[i]
        if i in S:
            ok &= (_abs(v) <= ptol) & (r > 1e-7 * size)
            u0, u1 = f0 / r, f1 / r
            row = [G[b] * u0 + G[b + 3] * u1, G[b + 1] * u0 + G[b + 4] * u1,
                   G[b + 2] * u0 + G[b + 5] * u1]
            row[i] = row[i] - k[i]
            rows.append(row)
        else:
            ok &= v <= ptol
        ok &= (lo[i] - N[i] <= ptol) & (N[i] - hi[i] <= ptol)
    if len(rows) == 3:
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = rows
        m00 = b1 * c2 - b2 * c1
        m01 = b2 * c0 - b0 * c2
        m02 = b0 * c1 - b1 * c0
        det = a0 * m00 + a1 * m01 + a2 * m02
        # dependent rows give no multipliers (as _walk.vertex_multipliers)
        ok &= _abs(det) > SINGULAR * _sqrt((a0 * a0 + a1 * a1 + a2 * a2)
                                           * (b0 * b0 + b1 * b1 + b2 * b2)
                                           * (c0 * c0 + c1 * c1 + c2 * c2))
        idet = 1.0 / det
        lam = (-(m00 + m01 + m02) * idet,
               -((c1 * a2 - c2 * a1) + (c2 * a0 - c0 * a2) + (c0 * a1 - c1 * a0)) * idet,
               -((a1 * b2 - a2 * b1) + (a2 * b0 - a0 * b2) + (a0 * b1 - a1 * b0)) * idet)
    else:
        (a0, a1, a2), (b0, b1, b2) = rows
        gaa = a0 * a0 + a1 * a1 + a2 * a2
        gab = a0 * b0 + a1 * b1 + a2 * b2
        gbb = b0 * b0 + b1 * b1 + b2 * b2
        idet = 1.0 / (gaa * gbb - gab * gab)
        ca, cb = a0 + a1 + a2, b0 + b1 + b2
        la = -(gbb * ca - gab * cb) * idet
        lb = -(gaa * cb - gab * ca) * idet
        ok &= _max(_max(_abs(1.0 + a0 * la + b0 * lb), _abs(1.0 + a1 * la + b1 * lb)),
                   _abs(1.0 + a2 * la + b2 * lb)) <= TOL
        lam = (la, lb)
    for v in lam:
        ok &= v >= -TOL     # (NaN from a singular system fails here)
    return ok


def _to_cone(w, v):
    """Apply the Nesterov-Todd scaling ``W`` (unit part ``w``, factor ``eta``) to ``v``."""
    w0, w1, w2, eta, ie, c1 = w
    v0, v1, v2 = v
    a_ = w1 * v1 + w2 * v2
    t_ = a_ * c1 + v0
    return (w0 * v0 + a_) * eta, (v1 + w1 * t_) * eta, (v2 + w2 * t_) * eta


def _from_cone(w, v):
    """Apply ``W^-1`` to ``v``."""
    w0, w1, w2, eta, ie, c1 = w
    v0, v1, v2 = v
    a_ = w1 * v1 + w2 * v2
    t_ = a_ * c1 - v0
    return (w0 * v0 - a_) * ie, (v1 + w1 * t_) * ie, (v2 + w2 * t_) * ie


def _step(lv, d):
    """Largest ``alpha`` with ``lv + alpha d`` in the cone (``lv`` interior), per member."""
    l0, l1, l2 = lv
    d0, d1, d2 = d
    a = d0 * d0 - d1 * d1 - d2 * d2
    b = l0 * d0 - l1 * d1 - l2 * d2
    c = l0 * l0 - l1 * l1 - l2 * l2
    disc = b * b - a * c
    hit = (a < 0) | ((b < 0) & (disc >= 0))
    den = _sqrt(_max(disc, 0.0)) - b
    return _where(hit, _where(den > 0, c / den, 0.0), np.inf)


def _lean_ipm(g, G, k, steps=IPM_STEPS):
    """
    Run a few iterations of the lean interior point (:mod:`._ipm3`, no rows) on arrays.

    Nesterov-Todd scaling and Mehrotra's predictor-corrector, one 3x3 Cholesky factor per
    member and iteration. Returns the point ``N`` (3, m) and each cone's activity
    ``z_0 / (z_0 + s_0 - |(s_1, s_2)|)`` (3, m): near 1 for a cone on its surface at the
    optimum, near 0 for one with friction to spare.

    """
    m = g.shape[1]
    n = [1.0 + (_abs(g[2 * i]) + _abs(g[2 * i + 1])) / k[i] for i in range(3)]
    one, zero = np.ones(m), np.zeros(m)
    s, z = [], []
    for i in range(3):
        b = 6 * i
        s1 = g[2 * i] + G[b] * n[0] + G[b + 1] * n[1] + G[b + 2] * n[2]
        s2 = g[2 * i + 1] + G[b + 3] * n[0] + G[b + 4] * n[1] + G[b + 5] * n[2]
        s0 = k[i] * n[i]
        s.append((s0 + _max(_sqrt(s1 * s1 + s2 * s2) - s0, 0.0) + 1.0, s1, s2))
        z.append((one, zero, zero))
    for _ in range(steps):
        # residuals rd = 1 - sum A^T z, rp = A N + b - s; the gap
        rd = [one, one, one]
        rp = []
        gap = 0.0
        for i in range(3):
            b = 6 * i
            z0, z1, z2 = z[i]
            rd = [rd[j] - (G[b + j] * z1 + G[b + 3 + j] * z2) for j in range(3)]
            rd[i] = rd[i] - k[i] * z0
            s0, s1, s2 = s[i]
            rp.append((k[i] * n[i] - s0,
                       g[2 * i] + G[b] * n[0] + G[b + 1] * n[1] + G[b + 2] * n[2] - s1,
                       g[2 * i + 1] + G[b + 3] * n[0] + G[b + 4] * n[1] + G[b + 5] * n[2] - s2))
            gap = gap + s0 * z0 + s1 * z1 + s2 * z2
        mu = gap / 3.0
        # scaling per cone, lam = W^-1 s, and M = W^-1 A (columns A e_j)
        W, M, lam = [], [], []
        for i in range(3):
            s0, s1, s2 = s[i]
            z0, z1, z2 = z[i]
            ds = _sqrt(s0 * s0 - s1 * s1 - s2 * s2)
            dz = _sqrt(z0 * z0 - z1 * z1 - z2 * z2)
            sb0, sb1, sb2 = s0 / ds, s1 / ds, s2 / ds
            zb0, zb1, zb2 = z0 / dz, z1 / dz, z2 / dz
            ig = 0.5 / _sqrt(0.5 * (1.0 + sb0 * zb0 + sb1 * zb1 + sb2 * zb2))
            eta = _sqrt(ds / dz)
            w0 = (sb0 + zb0) * ig
            w = (w0, (sb1 - zb1) * ig, (sb2 - zb2) * ig, eta, 1.0 / eta, 1.0 / (1.0 + w0))
            W.append(w)
            lam.append(_from_cone(w, s[i]))
            b = 6 * i
            M.append([_from_cone(w, (k[i] if j == i else zero, G[b + j], G[b + 3 + j]))
                      for j in range(3)])
        # H = sum M^T M, Cholesky
        h = [[0.0] * 3 for _ in range(3)]
        for i in range(3):
            cols = M[i]
            for r in range(3):
                for c in range(r, 3):
                    h[r][c] = h[r][c] + (cols[r][0] * cols[c][0] + cols[r][1] * cols[c][1]
                                         + cols[r][2] * cols[c][2])
        l00 = _sqrt(h[0][0])
        l10, l20 = h[0][1] / l00, h[0][2] / l00
        l11 = _sqrt(h[1][1] - l10 * l10)
        l21 = (h[1][2] - l20 * l10) / l11
        l22 = _sqrt(h[2][2] - l20 * l20 - l21 * l21)
        p = [_from_cone(W[i], rp[i]) for i in range(3)]

        def direction(q):
            # dN from H dN = -rd + sum M^T (q - p); then dS = M dN + p, dZ = q - p - M dN
            r = [-rd[0], -rd[1], -rd[2]]
            us = []
            for i in range(3):
                u = (q[i][0] - p[i][0], q[i][1] - p[i][1], q[i][2] - p[i][2])
                us.append(u)
                for j in range(3):
                    col = M[i][j]
                    r[j] = r[j] + col[0] * u[0] + col[1] * u[1] + col[2] * u[2]
            y0 = r[0] / l00
            y1 = (r[1] - l10 * y0) / l11
            y2 = (r[2] - l20 * y0 - l21 * y1) / l22
            d2 = y2 / l22
            d1 = (y1 - l21 * d2) / l11
            d0 = (y0 - l10 * d1 - l20 * d2) / l00
            dS, dZ = [], []
            for i in range(3):
                a, b_, c = M[i]
                mv = [a[t] * d0 + b_[t] * d1 + c[t] * d2 for t in range(3)]
                dS.append((mv[0] + p[i][0], mv[1] + p[i][1], mv[2] + p[i][2]))
                dZ.append((us[i][0] - mv[0], us[i][1] - mv[1], us[i][2] - mv[2]))
            return (d0, d1, d2), dS, dZ

        def steplen(dS, dZ):
            a = np.inf
            for i in range(3):
                a = _min(a, _min(_step(lam[i], dS[i]), _step(lam[i], dZ[i])))
            return a

        # predictor (affine scaling), then Mehrotra's corrector
        _, dSa, dZa = direction([(-v[0], -v[1], -v[2]) for v in lam])
        aa = _min(steplen(dSa, dZa), 1.0)
        ga = 0.0
        for i in range(3):
            for t in range(3):
                ga = ga + (lam[i][t] + aa * dSa[i][t]) * (lam[i][t] + aa * dZa[i][t])
        smu = (ga / gap) ** 3 * mu
        qc = []
        for i in range(3):
            l0, l1, l2 = lam[i]
            s0, s1, s2 = dSa[i]
            t0, t1, t2 = dZa[i]
            r0 = smu - (l0 * l0 + l1 * l1 + l2 * l2) - (s0 * t0 + s1 * t1 + s2 * t2)
            r1 = -2.0 * l0 * l1 - (s0 * t1 + t0 * s1)
            r2 = -2.0 * l0 * l2 - (s0 * t2 + t0 * s2)
            q0 = (l0 * r0 - l1 * r1 - l2 * r2) / (l0 * l0 - l1 * l1 - l2 * l2)
            qc.append((q0, (r1 - q0 * l1) / l0, (r2 - q0 * l2) / l0))
        dN, dS, dZ = direction(qc)
        al = _min(0.99 * steplen(dS, dZ), 1.0)
        n = [n[j] + al * dN[j] for j in range(3)]
        for i in range(3):
            li = lam[i]
            s[i] = _to_cone(W[i], tuple(li[t] + al * dS[i][t] for t in range(3)))
            z[i] = _from_cone(W[i], tuple(li[t] + al * dZ[i][t] for t in range(3)))
    act = []
    for i in range(3):
        s0, s1, s2 = s[i]
        act.append(z[i][0] / (z[i][0] + s0 - _sqrt(s1 * s1 + s2 * s2) + 1e-300))
    return np.stack(n), np.stack(act)
