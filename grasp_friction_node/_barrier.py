"""
Primal log-barrier method for ``min sum N`` from a strictly feasible point (Python floats).

The fallback for loads that the min-max ratio finds holdable but whose least forces the
primal-dual methods do not find: near the feasibility threshold, where the least forces
are tens to thousands of times the load's friction scale and a finger sits near its apex
or its lower limit, their duals grow and the Nesterov-Todd scaling loses its digits
(docs/grip.md, "Known issues", E, F, G). A primal barrier has no duals: from a point
inside every cone it stays inside, and its gap to the optimum is bounded by ``nu / t``
on the central path (Boyd & Vandenberghe, *Convex Optimization*, 11.3).

The cone ``|f_i| <= k_i N_i`` (``f_i = g_i + G_i N``) gets the barrier
``-log(k_i N_i - |f_i|) - log(k_i N_i + |f_i|)``, the usual ``-log(k^2 N^2 - |f|^2)``
written as two factors so that the slack ``k_i N_i - |f_i|`` keeps its digits where it is
small next to the force (its product form cancels there). Its gradient and Hessian, with
``u = f / |f|``, ``u'`` its normal in the tangent plane, ``a = k N - |f|``,
``b = k N + |f|``, ``p = k e_i - G_i^T u``, ``q = k e_i + G_i^T u``, ``v = G_i^T u'``::

    grad = -p / a - q / b
    hess = p p^T / a^2 + q q^T / b^2 + 2 v v^T / (a b)

"""

import math

#: Barrier parameter ``nu``: 2 per cone, 1 per finite force limit.
CONE_NU = 2
#: Factor by which ``t`` grows between centerings.
T_GROWTH = 20.0
#: Newton decrement squared that ends a centering (the last one: :data:`FINAL_DECREMENT`).
DECREMENT = 0.1
FINAL_DECREMENT = 1e-10
#: Newton steps per centering, and in all.
MAX_CENTER = 100
MAX_NEWTON = 400


def _value(g, G, k, lo, hi, x, t):
    """Barrier objective ``t sum x + barriers`` at ``x``, or inf outside (NaN fails too)."""
    log, sqrt = math.log, math.sqrt
    x0, x1, x2 = x
    v = t * (x0 + x1 + x2)
    for i in range(3):
        o = 6 * i
        f0 = g[2 * i] + G[o] * x0 + G[o + 1] * x1 + G[o + 2] * x2
        f1 = g[2 * i + 1] + G[o + 3] * x0 + G[o + 4] * x1 + G[o + 5] * x2
        r = sqrt(f0 * f0 + f1 * f1)
        kn = k[i] * x[i]
        a = kn - r
        if not a > 0.0:
            return math.inf
        v -= log(a) + log(kn + r)
        if lo[i] > 0.0:
            d = x[i] - lo[i]
            if not d > 0.0:
                return math.inf
            v -= log(d)
        if hi[i] < math.inf:
            d = hi[i] - x[i]
            if not d > 0.0:
                return math.inf
            v -= log(d)
    return v


def _newton_step(g, G, k, lo, hi, x, t):
    """
    Newton direction of the barrier objective and the decrement squared, or None.

    The Hessian is ``M^T M``, ``M`` the rows ``p / a``, ``q / b``, ``v sqrt(2 / (a b))``
    of every cone and ``e_i / d`` of every finite limit at distance ``d``. The step is
    solved through ``M = Q R`` (Gram-Schmidt, twice), not by forming ``M^T M``: near the
    optimum its condition number is the square of ``R``'s, beyond what float64 holds where
    the forces are far above the load (the Hessian had come out singular there).
    """
    sqrt = math.sqrt
    gr = [t, t, t]
    rows = []
    for i in range(3):
        o = 6 * i
        Gi = G[o:o + 6]
        f0 = g[2 * i] + Gi[0] * x[0] + Gi[1] * x[1] + Gi[2] * x[2]
        f1 = g[2 * i + 1] + Gi[3] * x[0] + Gi[4] * x[1] + Gi[5] * x[2]
        r = sqrt(f0 * f0 + f1 * f1)
        u0, u1 = (f0 / r, f1 / r) if r > 0.0 else (1.0, 0.0)
        kn = k[i] * x[i]
        a, b = kn - r, kn + r
        ia, ib, w = 1.0 / a, 1.0 / b, sqrt(2.0 / (a * b))
        p = [-(Gi[j] * u0 + Gi[3 + j] * u1) * ia for j in range(3)]
        q = [(Gi[j] * u0 + Gi[3 + j] * u1) * ib for j in range(3)]
        p[i] += k[i] * ia
        q[i] += k[i] * ib
        for j in range(3):
            gr[j] -= p[j] + q[j]
        rows += [p, q, [(Gi[3 + j] * u0 - Gi[j] * u1) * w for j in range(3)]]
        e = [0.0, 0.0, 0.0]
        if lo[i] > 0.0:
            d = 1.0 / (x[i] - lo[i])
            gr[i] -= d
            e[i] = d
            rows.append(list(e))
        if hi[i] < math.inf:
            d = 1.0 / (hi[i] - x[i])
            gr[i] += d
            e[i] = d
            rows.append(list(e))
    # columns of M, orthogonalised in turn: M = Q R
    cols = [[rw[j] for rw in rows] for j in range(3)]
    R = [[0.0] * 3 for _ in range(3)]
    Q = []
    for j in range(3):
        c = cols[j]
        for _ in range(2):
            for m, qm in enumerate(Q):
                d = sum(a * b for a, b in zip(qm, c))
                R[m][j] += d
                c = [a - d * b for a, b in zip(c, qm)]
        n = sqrt(sum(a * a for a in c))
        if not (n > 0.0 and n < math.inf):
            return None
        R[j][j] = n
        Q.append([a / n for a in c])
    # R^T y = -gr, then R dx = y; the decrement is |y|^2
    y0 = -gr[0] / R[0][0]
    y1 = (-gr[1] - R[0][1] * y0) / R[1][1]
    y2 = (-gr[2] - R[0][2] * y0 - R[1][2] * y1) / R[2][2]
    d2 = y2 / R[2][2]
    d1 = (y1 - R[1][2] * d2) / R[1][1]
    d0 = (y0 - R[0][1] * d1 - R[0][2] * d2) / R[0][0]
    dx = [d0, d1, d2]
    dec = y0 * y0 + y1 * y1 + y2 * y2
    if not (dec < math.inf and d0 == d0 and d1 == d1 and d2 == d2):
        return None
    return dx, dec


def strictly_inside(g, G, k, lo, hi, x):
    """``x`` lies strictly inside every cone and force limit (finite barrier)."""
    return _value(g, G, k, lo, hi, x, 0.0) < math.inf


def barrier_sum(g, G, k, lo, hi, x, gap=1e-10):
    """
    ``min sum N`` by the primal log-barrier method, from ``x`` strictly inside.

    Parameters
    ----------
    g : list of 6 floats
        ``g_ia`` finger-major (scaled).
    G : list of 18 floats
        ``G_iaj`` at index ``6 i + 3 a + j``.
    k : list of 3 floats
        Cone slopes ``mu_i / s``.
    lo, hi : lists of 3 floats
        Force limits (scaled; ``hi`` may be inf).
    x : sequence of 3 floats
        A start strictly inside every cone and limit (:func:`strictly_inside`).
    gap : float
        Bound on ``(sum N - optimum) / sum N`` at which to stop.

    Returns
    -------
    (N, iterations, bound) or None
        The last centred point (strictly feasible), the Newton steps taken and the bound
        ``nu / t`` on its excess total over the optimum (scaled units; above ``gap``
        where rounding ended the iteration first); ``None`` if ``x`` is not strictly
        inside or the first centering fails.

    """
    x = [float(x[0]), float(x[1]), float(x[2])]
    if not strictly_inside(g, G, k, lo, hi, x):
        return None
    nu = 3 * CONE_NU + sum(1 for v in lo if v > 0.0) + sum(1 for v in hi if v < math.inf)
    # the t whose centring residual at x is least (x may be far off the central path
    # of nu / sum x: near a boundary the first centring then took over 60 steps)
    t = nu / (x[0] + x[1] + x[2])
    s0, s1 = _newton_step(g, G, k, lo, hi, x, 0.0), _newton_step(g, G, k, lo, hi, x, 1.0)
    if s0 is not None and s1 is not None:
        num = s0[0][0] + s0[0][1] + s0[0][2]
        den = num - (s1[0][0] + s1[0][1] + s1[0][2])
        if den > 0.0 and 0.0 < num / den < math.inf:
            t = num / den
    its = 0
    centred = None
    while its < MAX_NEWTON:
        final = nu / t <= gap * (x[0] + x[1] + x[2])
        ok = False
        for _ in range(MAX_CENTER):
            step = _newton_step(g, G, k, lo, hi, x, t)
            if step is None:
                break
            dx, dec = step
            if dec <= (FINAL_DECREMENT if final else DECREMENT):
                ok = True
                break
            its += 1
            # damped Newton on a self-concordant function: the step 1 / (1 + lambda) stays
            # inside and descends, a full step once lambda < 1/4 converges quadratically
            # (no line search on the value, whose digits go to t sum N as t grows)
            lam = math.sqrt(dec)
            st = 1.0 if lam < 0.25 else 1.0 / (1.0 + lam)
            while True:
                xn = [x[0] + st * dx[0], x[1] + st * dx[1], x[2] + st * dx[2]]
                if strictly_inside(g, G, k, lo, hi, xn):
                    break
                st *= 0.5
                if st < 1e-12:
                    break
            if st < 1e-12:
                break
            x = xn
        if not ok:
            break
        centred = (list(x), nu / t)
        if final:
            break
        t *= T_GROWTH
    if centred is None:
        return None
    return centred[0], its, centred[1]
