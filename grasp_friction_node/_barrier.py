"""
Primal log-barrier method for the grip problem from a strictly feasible point (floats).

The fallback for loads that the min-max ratio finds holdable but whose least forces the
primal-dual methods do not find: near the feasibility threshold, where the least forces
are tens to millions of times the load's friction scale and a finger sits near its apex
or its lower limit, their duals grow and the Nesterov-Todd scaling loses its digits
(docs/grip.md, "Known issues", E, F, G). A primal barrier has no duals: from a point
inside every cone it stays inside, and its excess over the optimum is bounded by
``nu / t`` on the central path (Boyd & Vandenberghe, *Convex Optimization*, 11.3).

The variables are ``z = N`` for ``min sum N`` (:func:`barrier_sum`) or ``z = (N, t)`` for
the least largest force, ``min t`` with ``N_i <= t`` (:func:`barrier_max`). The cone
``|f_i| <= k_i N_i`` (``f_i = g_i + G_i N``) gets the barrier
``-log(k_i N_i - |f_i|) - log(k_i N_i + |f_i|)``, the usual ``-log(k^2 N^2 - |f|^2)``
written as two factors so that the slack ``k_i N_i - |f_i|`` keeps its digits where it is
small next to the force (its product form cancels there); a linear row ``a.z > b`` gets
``-log(a.z - b)``. With ``u = f / |f|``, ``u'`` its normal in the tangent plane,
``a = k N - |f|``, ``b = k N + |f|``, ``p = k e_i - G_i^T u``, ``q = k e_i + G_i^T u``,
``v = G_i^T u'``, a cone's gradient and Hessian are::

    grad = -p / a - q / b
    hess = p p^T / a^2 + q q^T / b^2 + 2 v v^T / (a b)

"""

import math

#: Barrier parameter of a cone (a linear row counts 1).
CONE_NU = 2
#: Factor by which ``t`` grows between centerings.
T_GROWTH = 20.0
#: Newton decrement squared that ends a centering (the last one: :data:`FINAL_DECREMENT`).
DECREMENT = 0.1
FINAL_DECREMENT = 1e-10
#: Newton steps per centering, and in all.
MAX_CENTER = 100
MAX_NEWTON = 400


def _rows(lo, hi, n):
    """Linear rows ``(a, b)``, ``a.z > b``: the finite limits, and ``t > N_i`` if ``n == 4``."""
    rows = []
    for i in range(3):
        e = [0.0] * n
        if lo[i] > 0.0:
            e[i] = 1.0
            rows.append((list(e), lo[i]))
        if hi[i] < math.inf:
            e[i] = -1.0
            rows.append((list(e), -hi[i]))
        if n == 4:
            e[i], e[3] = -1.0, 1.0
            rows.append((list(e), 0.0))
    return rows


def _value(g, G, k, lin, z, kappa=0.0):
    """Barrier at ``z`` without the objective, or inf outside (NaN fails too)."""
    log, sqrt = math.log, math.sqrt
    x0, x1, x2 = z[0], z[1], z[2]
    v = 0.0
    for i in range(3):
        o = 6 * i
        f0 = g[2 * i] + G[o] * x0 + G[o + 1] * x1 + G[o + 2] * x2
        f1 = g[2 * i + 1] + G[o + 3] * x0 + G[o + 4] * x1 + G[o + 5] * x2
        r = sqrt(f0 * f0 + f1 * f1)
        kn = k[i] * z[i] + kappa * z[-1]
        a = kn - r
        if not a > 0.0:
            return math.inf
        v -= log(a) + log(kn + r)
    for a, b in lin:
        d = sum(c * w for c, w in zip(a, z)) - b
        if not d > 0.0:
            return math.inf
        v -= log(d)
    return v


def _newton_step(g, G, k, lin, z, c, t, kappa=0.0):
    """
    Newton direction of ``t c.z + barrier`` and the decrement squared, or None.

    The Hessian is ``M^T M``, ``M`` the rows ``p / a``, ``q / b``, ``v sqrt(2 / (a b))``
    of every cone and ``a / d`` of every linear row at distance ``d``. The step is solved
    through ``M = Q R`` (Gram-Schmidt, twice), not by forming ``M^T M``: near the optimum
    its condition number is the square of ``R``'s, beyond what float64 holds where the
    forces are far above the load (the Hessian had come out singular there).
    """
    sqrt = math.sqrt
    n = len(z)
    gr = [t * ci for ci in c]
    rows = []
    for i in range(3):
        o = 6 * i
        Gi = G[o:o + 6]
        f0 = g[2 * i] + Gi[0] * z[0] + Gi[1] * z[1] + Gi[2] * z[2]
        f1 = g[2 * i + 1] + Gi[3] * z[0] + Gi[4] * z[1] + Gi[5] * z[2]
        r = sqrt(f0 * f0 + f1 * f1)
        u0, u1 = (f0 / r, f1 / r) if r > 0.0 else (1.0, 0.0)
        kn = k[i] * z[i] + kappa * z[-1]
        a, b = kn - r, kn + r
        ia, ib, w = 1.0 / a, 1.0 / b, sqrt(2.0 / (a * b))
        Gu = [Gi[j] * u0 + Gi[3 + j] * u1 for j in range(3)] + [0.0] * (n - 3)
        p = [-v * ia for v in Gu]
        q = [v * ib for v in Gu]
        p[i] += k[i] * ia
        q[i] += k[i] * ib
        if kappa:
            p[3] += kappa * ia
            q[3] += kappa * ib
        for j in range(n):
            gr[j] -= p[j] + q[j]
        rows += [p, q, [(Gi[3 + j] * u0 - Gi[j] * u1) * w for j in range(3)] + [0.0] * (n - 3)]
    for a, b in lin:
        d = 1.0 / (sum(v * w for v, w in zip(a, z)) - b)
        row = [v * d for v in a]
        for j in range(n):
            gr[j] -= row[j]
        rows.append(row)
    # columns of M, orthogonalised in turn: M = Q R
    R = [[0.0] * n for _ in range(n)]
    Q = []
    for j in range(n):
        col = [rw[j] for rw in rows]
        for _ in range(2):
            for m, qm in enumerate(Q):
                d = sum(a * b for a, b in zip(qm, col))
                R[m][j] += d
                col = [a - d * b for a, b in zip(col, qm)]
        nrm = sqrt(sum(a * a for a in col))
        if not (nrm > 0.0 and nrm < math.inf):
            return None
        R[j][j] = nrm
        Q.append([a / nrm for a in col])
    # R^T y = -gr, then R dz = y; the decrement is |y|^2
    y = [0.0] * n
    for j in range(n):
        y[j] = (-gr[j] - sum(R[m][j] * y[m] for m in range(j))) / R[j][j]
    dz = [0.0] * n
    for j in reversed(range(n)):
        dz[j] = (y[j] - sum(R[j][m] * dz[m] for m in range(j + 1, n))) / R[j][j]
    dec = sum(v * v for v in y)
    if not (dec < math.inf and all(v == v for v in dz)):
        return None
    return dz, dec


def strictly_inside(g, G, k, lo, hi, x):
    """``x`` (3 floats) lies strictly inside every cone and force limit."""
    return _value(g, G, k, _rows(lo, hi, 3), x) < math.inf


def _barrier(g, G, k, lin, z, c, gap, kappa=0.0, below=None):
    """
    Run the barrier method on ``min c.z`` from ``z`` strictly inside (:func:`barrier_sum`).

    ``kappa``: the cones are ``|f_i| <= k_i N_i + kappa z_3`` (a phase one); ``below``:
    stop as soon as ``c.z`` is below it (returning that point, its bound None).
    """
    if not _value(g, G, k, lin, z, kappa) < math.inf:
        return None
    nu = 3 * CONE_NU + len(lin)
    scale = max(abs(v) for v in z)
    obj = sum(a * b for a, b in zip(c, z))
    # the t whose centring residual at z is least (z may be far off the central path
    # of nu / c.z: near a boundary the first centring then took over 60 steps)
    t = nu / obj if obj > 0.0 else nu / max(scale, 1.0)
    s0 = _newton_step(g, G, k, lin, z, c, 0.0, kappa)
    s1 = _newton_step(g, G, k, lin, z, c, 1.0, kappa)
    if s0 is not None and s1 is not None:
        num = sum(a * b for a, b in zip(c, s0[0]))
        den = num - sum(a * b for a, b in zip(c, s1[0]))
        if den > 0.0 and 0.0 < num / den < math.inf:
            t = num / den
    its = 0
    centred = None
    while its < MAX_NEWTON:
        obj = sum(a * b for a, b in zip(c, z))
        final = nu / t <= gap * max(abs(obj), 1e-300)
        ok = False
        for _ in range(MAX_CENTER):
            step = _newton_step(g, G, k, lin, z, c, t, kappa)
            if step is None:
                break
            dz, dec = step
            if dec <= (FINAL_DECREMENT if final else DECREMENT):
                ok = True
                break
            its += 1
            # damped Newton on a self-concordant function: the step 1 / (1 + lambda) stays
            # inside and descends, a full step once lambda < 1/4 converges quadratically
            # (no line search on the value, whose digits go to t c.z as t grows)
            lam = math.sqrt(dec)
            st = 1.0 if lam < 0.25 else 1.0 / (1.0 + lam)
            while st > 1e-12:
                zn = [a + st * b for a, b in zip(z, dz)]
                if _value(g, G, k, lin, zn, kappa) < math.inf:
                    break
                st *= 0.5
            else:
                break
            z = zn
            if below is not None and sum(a * b for a, b in zip(c, z)) < below:
                return z, its, None
        if not ok:
            break
        centred = (list(z), nu / t)
        if final:
            break
        t *= T_GROWTH
    if centred is None or not max(abs(v) for v in centred[0]) < 1e12 * max(scale, 1.0):
        return None
    return centred[0], its, centred[1]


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
    z = [float(x[0]), float(x[1]), float(x[2])]
    return _barrier(g, G, k, _rows(lo, hi, 3), z, (1.0, 1.0, 1.0), gap)


def barrier_max(g, G, k, lo, hi, x, gap=1e-10):
    """
    Find the least largest force ``min t``, ``N_i <= t``, by the barrier method from ``x``.

    Arguments as for :func:`barrier_sum`; the start's ``t`` is set a little above its
    largest force. Returns ``(N + [t], iterations, bound)`` (the bound on ``t``'s excess)
    or None.
    """
    z = [float(x[0]), float(x[1]), float(x[2])]
    top = max(z)
    z.append(top * (1.0 + 1e-6) + 1e-300)
    return _barrier(g, G, k, _rows(lo, hi, 4), z, (0.0, 0.0, 0.0, 1.0), gap)


def phase_one(g, G, k, lo, hi, x, cap):
    """
    Find a point strictly inside every cone and limit, by the barrier on ``min tau``.

    The cones widened to ``|f_i| <= k_i N_i + tau`` hold at ``x`` for a large enough
    ``tau``; the forces are kept above their lower limits (or zero) and their total
    below ``cap`` (a compact set). The iteration stops as soon as ``tau`` is negative
    (by a hair of the forces' scale): the forces there hold the load with every cone
    slack. Arguments as for :func:`barrier_sum`; returns the forces (3 floats) or None
    (``tau`` stays above zero: no such point below ``cap``, to the barrier's accuracy).
    """
    n = [min(max(float(v), lo[i] * (1.0 + 1e-9), 1e-12 * cap), hi[i] * (1.0 - 1e-9))
         for i, v in enumerate(x)]
    if not n[0] + n[1] + n[2] < cap:
        return None
    lin = []
    for i in range(3):
        e = [0.0] * 4
        e[i] = 1.0
        lin.append((list(e), lo[i]))
        if hi[i] < math.inf:
            e[i] = -1.0
            lin.append((list(e), -hi[i]))
    lin.append(([-1.0, -1.0, -1.0, 0.0], -cap))
    sqrt = math.sqrt
    worst, scale = -math.inf, 0.0
    for i in range(3):
        o = 6 * i
        f0 = g[2 * i] + G[o] * n[0] + G[o + 1] * n[1] + G[o + 2] * n[2]
        f1 = g[2 * i + 1] + G[o + 3] * n[0] + G[o + 4] * n[1] + G[o + 5] * n[2]
        worst = max(worst, sqrt(f0 * f0 + f1 * f1) - k[i] * n[i])
        scale = max(scale, k[i] * n[i])
    z = n + [max(worst, 0.0) + 1e-3 * max(scale, 1.0)]
    out = _barrier(g, G, k, lin, z, (0.0, 0.0, 0.0, 1.0), 1e-12, kappa=1.0,
                   below=-1e-9 * max(scale, 1.0))
    if out is None or out[2] is not None:
        return None
    N = out[0][:3]
    return N if strictly_inside(g, G, k, lo, hi, N) else None
