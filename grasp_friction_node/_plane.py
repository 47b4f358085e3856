"""
The contact plane's structure of the friction map, and a closed-form unbounded best effort.

With the three contact points in a plane ``Pi``, take moments about the line through
two of them, ``p_a`` and ``p_b``. The normal lines ``nu_a``, ``nu_b`` and the friction
forces ``F_a``, ``F_b`` pass through it, so ``F_j`` (through ``p_j``) has the moment that
the load and ``N_j nu_j`` leave. Hence, in finger ``j``'s tangent plane, with ``d_j``
along ``Pi`` and ``e_j`` across it (orthonormal, in the tangent frame)::

    f_j(N) = (a_j + b_j N_j) e_j + (c_j + h_j . N) d_j

the part across ``Pi`` depends on ``N_j`` alone: the columns ``G_j[:, k != j]`` are
parallel (to ``d_j``), which holds to ~1e-16 on every grasp tried (:func:`split` checks
it per member).

Best effort at an unbounded squeeze
-----------------------------------
The ratio problem ``min max_j |f_j(N)| / (w_j N_j)`` then has the lower bound
``rho_j(N) >= |a_j / N_j + b_j| / w_j``. Let ``j`` be the finger of the largest
``rho_b = |b_j| / w_j``. If ``a_j b_j > 0`` the bound is ``|a_j| / (w_j N_j) + rho_b >
rho_b`` at every finite ``N``. If moreover some direction ``y`` (``y >= 0``,
``sum y = 1``) has ``h_j . y = 0`` and ``|h_k . y| <= q_k y_k`` for ``k != j``, with
``q_k = sqrt(rho_b^2 w_k^2 - b_k^2)``, then along ``N = y / s`` every ratio tends to at
most ``rho_b`` as ``s -> 0``. So ``rho* = rho_b``, approached only as the squeeze grows
without bound: the least-bad command is an unbounded squeeze. Those ``y`` are a segment
of the line ``h_j . y = 0`` in the simplex, cut by linear inequalities: a closed form.

It settled 515 of the 760 such members of a 100 000-member bench batch (the others: the
infimum is set by two fingers, or one finger's force stays finite), each in a few array
operations instead of a Dinkelbach iteration of ~85 interior-point steps, ``rho*`` equal
to the iteration's to 4e-15.

Components are floats or arrays ``(B,)`` as in :mod:`._socp` (``ops`` picks).

"""

import itertools
import math

import numpy as np

#: Relative tolerance of the parallel columns, of ``a_j`` against round-off and of the
#: segment's length (in the simplex, whose edges are of length ``sqrt(2)``).
TOL = 1e-9
#: Least ``sigma`` of :func:`_apex` relative to its scale (as ``._socp.MIN_SHARE``).
SHARE = 1e-7
#: Two fingers at the apex's worst ratio to this (relative) are a tie: both cones active.
TIE = 1e-12
#: The second active cone's multiplier tried in a tie (any one that certifies will do).
TIE_MULTIPLIERS = tuple(10.0 ** (e / 4.0) for e in range(-12, 13))


def _div(x, y, ops):
    """``x / y``; where ``y = 0`` the value is not used (a float gives 0, not an error)."""
    if ops.batch:
        with ops.quiet():
            return x / y
    return x / y if y != 0.0 else 0.0


def split(cones, ops):
    """
    Split each finger's friction into its parts across and along the contact plane.

    Parameters
    ----------
    cones : _socp.Cones
        ``f_j(N) = g_j + G_j N`` in the tangent frames.
    ops : _socp._Ops
        ``_socp.SCALAR`` (float components) or ``_socp.BATCH`` (arrays).

    Returns
    -------
    a, b : list of 3 components
        The part across the plane, ``a_j + b_j N_j`` (signed along ``e_j``).
    c : list of 3 components
        The load's part along the plane, ``c_j``.
    h : list of 3 lists of 3 components
        ``h[j][k]``: the part along the plane per unit ``N_k``.
    par : component (bool)
        Whether the columns ``G_j[:, k != j]`` are parallel to :data:`TOL`, every ``j``.

    """
    a, b, c, h = [], [], [], []
    par = True
    for j in range(3):
        Gj, gj = cones.G[j], cones.g[j]
        k1, k2 = [k for k in range(3) if k != j]
        n1 = ops.sqrt(Gj[0][k1] * Gj[0][k1] + Gj[1][k1] * Gj[1][k1])
        n2 = ops.sqrt(Gj[0][k2] * Gj[0][k2] + Gj[1][k2] * Gj[1][k2])
        nj = ops.sqrt(Gj[0][j] * Gj[0][j] + Gj[1][j] * Gj[1][j])
        first = n1 >= n2
        big = ops.maximum(n1, n2)
        d0 = _div(ops.where(first, Gj[0][k1], Gj[0][k2]), big, ops)
        d1 = _div(ops.where(first, Gj[1][k1], Gj[1][k2]), big, ops)
        # e = d rotated by 90 degrees; the other column must have no part along it
        other = ops.where(first, -d1 * Gj[0][k2] + d0 * Gj[1][k2],
                          -d1 * Gj[0][k1] + d0 * Gj[1][k1])
        scale = ops.maximum(big, nj)
        ok = (big > 0.0) & (ops.abs(other) <= TOL * scale) if ops.batch else (
            big > 0.0 and abs(other) <= TOL * scale)
        par = (par & ok) if ops.batch else (par and ok)
        a.append(-d1 * gj[0] + d0 * gj[1])
        b.append(-d1 * Gj[0][j] + d0 * Gj[1][j])
        c.append(d0 * gj[0] + d1 * gj[1])
        h.append([d0 * Gj[0][k] + d1 * Gj[1][k] for k in range(3)])
    return a, b, c, h, par


def unbounded_infimum(cones, ops):
    """
    Settle ratio problems whose least-bad command is an unbounded squeeze (module doc).

    Parameters
    ----------
    cones : _socp.Cones
        The ratio problem (``w`` its weights); members with an upper limit are not settled
        (at ``s = 0`` their forces would have to stay finite).
    ops : _socp._Ops
        ``_socp.SCALAR`` (float components) or ``_socp.BATCH`` (arrays).

    Returns
    -------
    settled : component (bool)
    rho : component
        ``rho* = rho_b`` where settled.
    y : list of 3 components
        A direction of the squeeze (the middle of the segment), where settled.

    """
    if not ops.batch and any(math.isfinite(v) for v in cones.hi):
        return False, math.nan, [math.nan] * 3
    a, b, c, h, par = split(cones, ops)
    w = cones.w
    rb = [ops.abs(b[j]) / w[j] for j in range(3)]
    rmax = ops.maximum(ops.maximum(rb[0], rb[1]), rb[2])
    gscale = 0.0
    for j in range(3):
        gscale = ops.maximum(gscale, ops.abs(cones.g[j][0]) + ops.abs(cones.g[j][1]))
    q = [ops.sqrt(ops.maximum(rmax * rmax * w[k] * w[k] - b[k] * b[k], 0.0)) for k in range(3)]
    if not ops.batch:
        if not par:
            return False, math.nan, [math.nan] * 3
        for j in range(3):          # (every finger at the largest: ties, as a batch)
            if rb[j] >= rmax and a[j] * b[j] > 0.0 and abs(a[j]) > TOL * gscale:
                ok, y = _segment(j, h, q, ops)
                if ok:
                    return True, rmax, y
        ties = []
        for i, k in _PAIRS:
            ok, rho, y, tied = _apex(i, k, cones, a, b, c, h, rb, ops)
            if ok:
                return True, rho, y
            if tied:
                ties.append((i, k))
        for (i, k), lam in itertools.product(ties, TIE_MULTIPLIERS):
            ok, rho, y, _ = _apex(i, k, cones, a, b, c, h, rb, ops, lam)
            if ok:
                return True, rho, y
        return False, math.nan, [math.nan] * 3
    free = ~np.isfinite(cones.hi[0]) & ~np.isfinite(cones.hi[1]) & ~np.isfinite(cones.hi[2])
    settled = ~(free & par)
    rho = np.full(np.shape(rmax), math.nan)
    y = [math.nan] * 3
    for j in range(3):
        ok, yj = _segment(j, h, q, ops)
        ok &= (rb[j] >= rmax) & (a[j] * b[j] > 0.0) & (np.abs(a[j]) > TOL * gscale) & ~settled
        y = [np.where(ok, yj[i], y[i]) for i in range(3)]
        rho = np.where(ok, rmax, rho)
        settled |= ok
    ties = []
    for i, k in _PAIRS:
        if settled.all():
            break
        ok, rk, yk, tied = _apex(i, k, cones, a, b, c, h, rb, ops)
        ok &= ~settled
        y = [np.where(ok, yk[m], y[m]) for m in range(3)]
        rho = np.where(ok, rk, rho)
        settled |= ok
        ties.append((i, k, tied))
    for (i, k, tied), lam in itertools.product(ties, TIE_MULTIPLIERS):
        if not (tied & ~settled).any():
            continue
        ok, rk, yk, _ = _apex(i, k, cones, a, b, c, h, rb, ops, lam)
        ok &= ~settled
        y = [np.where(ok, yk[m], y[m]) for m in range(3)]
        rho = np.where(ok, rk, rho)
        settled |= ok
    settled &= free & par
    return settled, rho, y


#: (finger at its apex, finger at the worst ratio), every ordered pair.
_PAIRS = tuple((i, k) for i in range(3) for k in range(3) if k != i)


def _apex(i, k, cones, a, b, c, h, rb, ops, lam=0.0):
    """
    Certify an infimum at an unbounded squeeze with finger ``i``'s force finite.

    In the ratio iteration's variables ``N = y / s`` (:func:`._socp.min_max_ratio`) the
    point is ``s = 0``, ``y = A`` with ``A_i = 0`` and ``h_i . A = 0`` (cone ``i`` at its
    apex), finger ``k`` at the worst ratio ``rho_k(A)`` and the third finger ``o`` below
    it. ``A`` is the least worst ratio if it minimises the convex
    ``phi_k = |s g_k + G_k y| - rho w_k y_k`` over the other cones at ``rho`` (then no
    point has every ratio below ``rho``): KKT with cone ``i``'s dual vector
    ``z' = alpha d_i + beta e_i``, ``|z'| <= z_0``, the multiplier ``nu`` of
    ``sum y = 1`` and ``sigma`` of ``s >= 0``. The ``y_k, y_o`` rows give ``alpha, nu``,
    the ``y_i`` row ``z_0`` as a function of ``beta`` (an interval where ``|z'| <= z_0``),
    and the ``s`` row ``sigma``, taken at its best end; ``sigma > 0`` also rules out a
    finite point at ``rho`` (it would make the Lagrangian negative). The ratio is
    approached by ``N = A / s`` plus a finite finger ``i`` that zeroes its friction along
    the plane, which needs ``rho_b,i < rho`` (``N_i`` large) or ``a_i b_i < 0``
    (``N_i = -a_i / b_i``, where its friction across the plane vanishes too).

    Where ``o`` ties with ``k`` (to :data:`TIE`: an antipodal pair, say), its cone is active
    too and may carry a multiplier ``lam > 0`` (``phi_k + lam phi_o`` in the Lagrangian);
    ``lam = 0`` otherwise. Any ``lam`` that certifies will do: the caller tries a few.

    Returns ``(ok, rho, y, tied)``.
    """
    w, g, G = cones.w, cones.g, cones.G
    o = 3 - i - k
    hi_ = h[i]
    den = hi_[o] - hi_[k]
    yk, yl = _div(hi_[o], den, ops), _div(-hi_[k], den, ops)
    A = [0.0, 0.0, 0.0]
    A[k], A[o] = yk, yl
    fk = [G[k][e][k] * yk + G[k][e][o] * yl for e in (0, 1)]
    fl = [G[o][e][k] * yk + G[o][e][o] * yl for e in (0, 1)]
    nk = ops.sqrt(fk[0] * fk[0] + fk[1] * fk[1])
    nl = ops.sqrt(fl[0] * fl[0] + fl[1] * fl[1])
    rho = _div(nk, w[k] * yk, ops)
    rl = _div(nl, w[o] * yl, ops)
    u = [_div(fk[0], nk, ops), _div(fk[1], nk, ops)]
    grad = [u[0] * G[k][0][m] + u[1] * G[k][1][m] for m in range(3)]
    grad[k] = grad[k] - rho * w[k]
    gs = u[0] * g[k][0] + u[1] * g[k][1]
    if lam is not None and not (isinstance(lam, float) and lam == 0.0):
        # finger o at the same ratio (a tie): its cone's multiplier lam >= 0 joins in
        v = [_div(fl[0], nl, ops), _div(fl[1], nl, ops)]
        for m in range(3):
            grad[m] = grad[m] + lam * ((v[0] * G[o][0][m] + v[1] * G[o][1][m])
                                       - (rho * w[o] if m == o else 0.0))
        gs = gs + lam * (v[0] * g[o][0] + v[1] * g[o][1])
    alpha = _div(grad[o] - grad[k], hi_[k] - hi_[o], ops)
    nu = -grad[k] - alpha * hi_[k]
    R = -grad[i] - alpha * hi_[i] - nu
    P = rho * w[i]
    P2b = P * P - b[i] * b[i]
    # rho_b,i < rho: |z'| <= z_0 on an interval of beta, sigma linear in beta: its best end
    disc = R * R - P2b * alpha * alpha
    root = P * ops.sqrt(ops.maximum(disc, 0.0))
    b1 = _div(-b[i] * R - root, P2b, ops)
    b2 = _div(-b[i] * R + root, P2b, ops)
    beta_in = ops.where(a[i] * b2 >= a[i] * b1, b2, b1)
    # rho_b,i > rho (finger i holds at N_i = -a_i / b_i, a_i b_i < 0): a half-line of
    # beta along b_i, where sigma falls; its end, the root with beta b_i - R >= 0
    Q = -P2b
    bb = ops.abs(b[i])
    root = P * ops.sqrt(ops.maximum(R * R + Q * alpha * alpha, 0.0))
    tp, tm = _div(bb * R + root, Q, ops), _div(bb * R - root, Q, ops)
    t1 = ops.where(bb * tp - R >= 0.0, tp, tm)
    beta_out = ops.where(b[i] > 0.0, t1, -t1)
    inner = P2b > TOL * P * P
    beta = ops.where(inner, beta_in, beta_out)
    sigma = gs + alpha * c[i] + beta * a[i]
    z0 = _div(beta * b[i] - R, P, ops)
    big = ops.sqrt(g[k][0] * g[k][0] + g[k][1] * g[k][1]) \
        + z0 * ops.sqrt(g[i][0] * g[i][0] + g[i][1] * g[i][1]) \
        + lam * ops.sqrt(g[o][0] * g[o][0] + g[o][1] * g[o][1])
    tied = (rl <= rho) & (rl >= rho * (1.0 - TIE)) if ops.batch else (
        rho * (1.0 - TIE) <= rl <= rho)
    # (a multiplier for cone o only where it is active: complementary slackness)
    other = ops.where(lam > 0.0, tied, rl < rho * (1.0 - TOL)) if ops.batch else (
        tied if lam > 0.0 else rl < rho * (1.0 - TOL))
    # finger i, finite, must get below rho within its limit: the least of
    # |a_i / N_i + b_i| / w_i over N_i >= lo_i (the bound above ignores lo_i: it holds
    # with it, but a lower limit can keep finger i from zeroing its friction across the
    # plane; a review's case had 0.2062 where 0.3847 is the least)
    lo = cones.lo[i]
    end = ops.where(lo > 0.0, ops.abs(_div(a[i], lo, ops) + b[i]), math.inf)
    # (a_i above round-off: N_i = -a_i / b_i at ~1e-17 would hang on its sign)
    gi = ops.abs(g[i][0]) + ops.abs(g[i][1])
    if ops.batch:
        # (-a_i / b_i >= lo_i: -a_i >= lo_i b_i for b_i > 0, -a_i <= lo_i b_i for b_i < 0)
        above = np.where(b[i] > 0.0, -a[i] >= lo * b[i], -a[i] <= lo * b[i])
        root = (a[i] * b[i] < 0.0) & above & (np.abs(a[i]) > TOL * gi)
        reach = np.where(root, 0.0, np.minimum(np.abs(b[i]), end)) < rho * w[i] * (1.0 - TOL)
        ok = ((yk > TOL) & (yl > TOL) & other & (nk > 0.0) & reach
              & (z0 >= 0.0) & (sigma > SHARE * big)
              & ((inner & (R < 0.0) & (disc >= 0.0)) | (P2b < -TOL * P * P)))
    else:
        root = a[i] * b[i] < 0.0 and -a[i] / b[i] >= lo and abs(a[i]) > TOL * gi
        reach = (0.0 if root else min(abs(b[i]), end)) < rho * w[i] * (1.0 - TOL)
        ok = (yk > TOL and yl > TOL and other and nk > 0.0 and reach
              and z0 >= 0.0 and sigma > SHARE * big
              and ((inner and R < 0.0 and disc >= 0.0) or P2b < -TOL * P * P))
    return ok, rho, A, tied


def _segment(j, h, q, ops):
    """
    Whether the directions ``y`` of the module doc for finger ``j`` form a segment.

    Returns ``(ok, y)``: a segment longer than :data:`TOL`, and its middle.
    """
    hj = h[j]
    # the line h_j . y = 0, sum y = 1: y = y0 + tau D, y0 of least norm
    D = [hj[1] - hj[2], hj[2] - hj[0], hj[0] - hj[1]]
    hh = hj[0] * hj[0] + hj[1] * hj[1] + hj[2] * hj[2]
    S = hj[0] + hj[1] + hj[2]
    det = 3.0 * hh - S * S          # 0: h_j along (1, 1, 1), no such line in the simplex
    al, be = _div(-S, det, ops), _div(hh, det, ops)
    y0 = [al * hj[i] + be for i in range(3)]
    # rows c . y <= 0: y_i >= 0, and |h_k . y| <= q_k y_k for the other fingers
    rows = [[-1.0 if i == m else 0.0 for i in range(3)] for m in range(3)]
    for k in range(3):
        if k != j:
            for sg in (1.0, -1.0):
                rows.append([sg * h[k][i] - (q[k] if i == k else 0.0) for i in range(3)])
    tlo, thi = -math.inf, math.inf
    for c in rows:
        c0 = c[0] * y0[0] + c[1] * y0[1] + c[2] * y0[2]
        c1 = c[0] * D[0] + c[1] * D[1] + c[2] * D[2]
        t = _div(-c0, c1, ops)
        tlo = ops.where(c1 < 0.0, ops.maximum(tlo, t), tlo)
        thi = ops.where(c1 > 0.0, ops.minimum(thi, t), thi)
        tlo = ops.where((c1 == 0.0) & (c0 > 0.0) if ops.batch else (c1 == 0.0 and c0 > 0.0),
                        math.inf, tlo)
    dn = ops.sqrt(D[0] * D[0] + D[1] * D[1] + D[2] * D[2])
    with ops.quiet():
        seg = (thi - tlo) * dn
        tm = 0.5 * (tlo + thi)
        y = [y0[i] + tm * D[i] for i in range(3)]
    # every finger in the squeeze (y_k = 0 would leave one finite, at its lower limit
    # perhaps: the apex case's, not this one's)
    ymin = ops.minimum(ops.minimum(y[0], y[1]), y[2])
    ok = (det > TOL * hh) & (seg > TOL) & (ymin > TOL) if ops.batch else (
        det > TOL * hh and seg > TOL and ymin > TOL)
    return ok, y
