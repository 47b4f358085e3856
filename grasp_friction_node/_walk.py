"""
Cold start of ``min sum N`` by a walk over the vertices and edges of the feasible set.

In the space of the normal forces each friction cone ``|g_i + G_i N| <= k_i N_i`` is a
convex cone, and the feasible set (their intersection) is bounded by three curved faces
``phi_i(N) = |g_i + G_i N| - k_i N_i = 0``. As in the simplex method for a linear
program, the optimum is a *vertex* (three faces meet: three equations in three unknowns)
or lies on an *edge* (two faces: the curve's lowest point). This module walks there:

1. Newton's method on the three faces from a start point (the one-actuator solution
   ``N = t 1``, which lies on the boundary, or the friction-free guess) finds a vertex;
2. its multipliers ``lam`` (``1 + sum lam_i grad phi_i = 0``) tell whether it is optimal;
   a negative one means that leaving face ``j`` lowers the total, so
3. Newton's method on the other two faces' KKT system finds the edge's lowest point, and
   a face that it violates is taken back in (step 1 again).

Each step is ~100 flops in Python floats. The walk is a fast path only: it returns a
candidate active set and point, which :func:`grasp_friction_node._socp.fast_sum`
certifies (KKT conditions to 1e-9); anything it cannot settle goes to the interior-point
method. Force limits are not part of the walk: the certificate rejects a candidate that
violates them.

The warm starts of the 1 kHz loop (:func:`vertex`, :func:`edge_warm`) use the same faces
and steps. The loops are written out in full, each with its own copy of the faces'
evaluation, the 3x3 Cramer step and the end point's friction: a shared helper would cost
a Python call per Newton step, a tenth of a step. (``duplicates`` lists these copies.)

"""

import math

#: Largest Newton step, relative to ``max(1, |N|)``: keeps the iteration on the branch of
#: the faces it started on (a full step can jump to another intersection of the quadrics).
STEP_CAP = 0.5
#: The walk's edge steps keep each force above ``1 - KEEPX`` of its value: from a vertex
#: with a poor multiplier the step along the curve overshot to negative forces, where
#: the model is meaningless (it halved the failures on random grasps).
KEEPX = 0.8
#: The walk leaves a vertex once its faces hold to ``EARLY`` (relative) and a multiplier
#: is negative: it is dropped anyway, and the edge's Newton steps need not start there.
EARLY = 1e-1
#: Newton iterations per vertex or edge.
MAX_ITER = 20
#: Active-set changes per walk.
MAX_CHANGES = 6


def _newton(g, G, k, S, n, lam, c=(1.0, 1.0, 1.0)):
    """
    Newton's method on the faces ``S`` (a vertex if 3, an edge if 2) for ``min c.N``.

    Returns ``(N, lam, violated, iterations)`` at convergence, else ``None``. ``lam`` are
    the multipliers of ``S``; ``violated`` is the face outside ``S`` with the largest
    violation, or ``None``.

    """
    sqrt = math.sqrt
    n0, n1, n2 = n
    m = len(S)
    la = lam
    d0 = d1 = d2 = math.inf
    it = 0
    for it in range(1, MAX_ITER + 1):
        rows = []
        res = []
        hs = []
        for i in S:
            b = 6 * i
            Ga, Gb, Gc, Gd, Ge, Gf = G[b], G[b + 1], G[b + 2], G[b + 3], G[b + 4], G[b + 5]
            f0 = g[2 * i] + Ga * n0 + Gb * n1 + Gc * n2
            f1 = g[2 * i + 1] + Gd * n0 + Ge * n1 + Gf * n2
            r = sqrt(f0 * f0 + f1 * f1)
            u0, u1 = f0 / r, f1 / r
            if i == 0:
                rows.append((Ga * u0 + Gd * u1 - k[0], Gb * u0 + Ge * u1, Gc * u0 + Gf * u1))
                res.append(r - k[0] * n0)
            elif i == 1:
                rows.append((Ga * u0 + Gd * u1, Gb * u0 + Ge * u1 - k[1], Gc * u0 + Gf * u1))
                res.append(r - k[1] * n1)
            else:
                rows.append((Ga * u0 + Gd * u1, Gb * u0 + Ge * u1, Gc * u0 + Gf * u1 - k[2]))
                res.append(r - k[2] * n2)
            if m == 2:
                # the face's curvature: Hessian of phi_i = q q^T / r
                hs.append((len(hs), Gd * u0 - Ga * u1, Ge * u0 - Gb * u1, Gf * u0 - Gc * u1, r))
        if m == 3:
            d0, d1, d2 = vertex_step(rows, res)
        else:
            out = edge_step(rows, res, hs, la, c)
            if out is None:
                return None
            (d0, d1, d2), la = out
        size = max(1.0, abs(n0), abs(n1), abs(n2))
        dm = max(abs(d0), abs(d1), abs(d2))
        if dm > STEP_CAP * size:
            sc = STEP_CAP * size / dm
            d0, d1, d2 = d0 * sc, d1 * sc, d2 * sc
        n0 += d0
        n1 += d1
        n2 += d2
        # a step this small leaves an error at rounding level (as in _socp.fast_sum)
        if dm <= 1e-9 * size:
            break
    else:
        if not dm <= 1e-8 * max(1.0, abs(n0), abs(n1), abs(n2)):
            return None
    if n0 < 0.0 or n1 < 0.0 or n2 < 0.0:
        return None
    if m == 3:
        la = vertex_multipliers(rows, c)
        if la is None:
            return None
    viol = None
    worst = 1e-12 * max(1.0, n0, n1, n2)
    for i in range(3):
        if i not in S:
            b = 6 * i
            f0 = g[2 * i] + G[b] * n0 + G[b + 1] * n1 + G[b + 2] * n2
            f1 = g[2 * i + 1] + G[b + 3] * n0 + G[b + 4] * n1 + G[b + 5] * n2
            v = sqrt(f0 * f0 + f1 * f1) - k[i] * (n0, n1, n2)[i]
            if v > worst:
                worst, viol = v, i
    return (n0, n1, n2), la, viol, it


def friction6(g, G, n0, n1, n2):
    """``f = g + G N`` as 6 floats (finger-major tangent components)."""
    return [g[0] + G[0] * n0 + G[1] * n1 + G[2] * n2,
            g[1] + G[3] * n0 + G[4] * n1 + G[5] * n2,
            g[2] + G[6] * n0 + G[7] * n1 + G[8] * n2,
            g[3] + G[9] * n0 + G[10] * n1 + G[11] * n2,
            g[4] + G[12] * n0 + G[13] * n1 + G[14] * n2,
            g[5] + G[15] * n0 + G[16] * n1 + G[17] * n2]


def vertex_step(rows, res):
    """Newton step ``d = -R^-1 res`` on three active rows, by Cramer's rule."""
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = rows
    ra, rb, rc = res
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
    return (-(m00 * ra + m10 * rb + m20 * rc) * idet, -(m01 * ra + m11 * rb + m21 * rc) * idet,
            -(m02 * ra + m12 * rb + m22 * rc) * idet)


#: Rows whose determinant is below this fraction of the product of their norms count as
#: dependent: the multipliers would be rounding noise (a finger whose friction depends on
#: its own force alone has a face gradient along e_i, parallel to a force-limit row).
SINGULAR = 1e-10


def vertex_multipliers(rows, c=(1.0, 1.0, 1.0)):
    """Multipliers of three active rows, ``R^T lam = -c`` by Cramer's rule (``None``: singular)."""
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = rows
    cx, cy, cz = c
    m00 = b1 * c2 - b2 * c1
    m01 = b2 * c0 - b0 * c2
    m02 = b0 * c1 - b1 * c0
    det = a0 * m00 + a1 * m01 + a2 * m02
    if not abs(det) > SINGULAR * math.sqrt((a0 * a0 + a1 * a1 + a2 * a2)
                                           * (b0 * b0 + b1 * b1 + b2 * b2)
                                           * (c0 * c0 + c1 * c1 + c2 * c2)):
        return None
    idet = 1.0 / det
    return (-(m00 * cx + m01 * cy + m02 * cz) * idet,
            -((c1 * a2 - c2 * a1) * cx + (c2 * a0 - c0 * a2) * cy
              + (c0 * a1 - c1 * a0) * cz) * idet,
            -((a1 * b2 - a2 * b1) * cx + (a2 * b0 - a0 * b2) * cy
              + (a0 * b1 - a1 * b0) * cz) * idet)


def edge_step(rows, res, hs, lam, c=(1.0, 1.0, 1.0)):
    """
    Newton step on two active rows (an edge) for ``min c.N``, and new multipliers.

    The least-norm step back to the curve plus a Newton step along it (the null direction
    ``z = a x b``) on the Lagrangian's stationarity, with the surfaces' curvature
    ``hs = [(q, r)]`` (Hessian ``lam q q^T / r`` each; an empty row of ``hs`` for a linear
    row is left out). Returns ``(d, lam)``, or ``None`` where the curvature along the edge
    is not positive.

    """
    cx, cy, cz = c
    (a0, a1, a2), (b0, b1, b2) = rows
    ra, rb = res
    gaa = a0 * a0 + a1 * a1 + a2 * a2
    gab = a0 * b0 + a1 * b1 + a2 * b2
    gbb = b0 * b0 + b1 * b1 + b2 * b2
    idet = 1.0 / (gaa * gbb - gab * gab)
    ya = -(gbb * ra - gab * rb) * idet
    yb = -(gaa * rb - gab * ra) * idet
    p0, p1, p2 = a0 * ya + b0 * yb, a1 * ya + b1 * yb, a2 * ya + b2 * yb
    z0 = a1 * b2 - a2 * b1
    z1 = a2 * b0 - a0 * b2
    z2 = a0 * b1 - a1 * b0
    hz0 = hz1 = hz2 = hp0 = hp1 = hp2 = zhz = zhp = 0.0
    for (row_k, q0, q1, q2, r) in hs:
        lk = lam[row_k] / r
        qz = q0 * z0 + q1 * z1 + q2 * z2
        qp = q0 * p0 + q1 * p1 + q2 * p2
        zhz += lk * qz * qz
        zhp += lk * qz * qp
        hz0 += lk * qz * q0
        hz1 += lk * qz * q1
        hz2 += lk * qz * q2
        hp0 += lk * qp * q0
        hp1 += lk * qp * q1
        hp2 += lk * qp * q2
    if not zhz > 0.0:
        return None
    alpha = -(cx * z0 + cy * z1 + cz * z2 + zhp) / zhz
    e0 = cx + hp0 + alpha * hz0
    e1 = cy + hp1 + alpha * hz1
    e2 = cz + hp2 + alpha * hz2
    ca = a0 * e0 + a1 * e1 + a2 * e2
    cb = b0 * e0 + b1 * e1 + b2 * e2
    return ((p0 + alpha * z0, p1 + alpha * z1, p2 + alpha * z2),
            (-(gbb * ca - gab * cb) * idet, -(gaa * cb - gab * ca) * idet))


def walk(g, G, k, n, S=(0, 1, 2)):
    """
    Walk from ``n`` to a candidate optimum of ``min sum N`` (force limits ignored).

    Parameters
    ----------
    g : list of 6 floats
        ``g_ia`` finger-major (scaled).
    G : list of 18 floats
        ``G_iaj`` at index ``6 i + 3 a + j``.
    k : list of 3 floats
        Cone slopes ``mu_i / s``.
    n : sequence of 3 floats
        Start point.
    S : tuple of int
        Faces assumed active at the start (3: a vertex, 2: an edge).

    Returns
    -------
    (N, S, iterations, f, lam) or None
        A point with all multipliers non-negative and no face violated, its faces, the
        Newton iterations taken, the friction there (6 floats) and the multipliers of
        ``S`` (of the point before the last Newton step, 1e-10 away); ``None`` where the
        walk fails (then the interior-point method decides). :func:`settle` certifies it.

    """
    S = tuple(S)
    lam = None if len(S) == 3 else (1.0 / k[S[0]], 1.0 / k[S[1]])
    its = 0
    try:
        for _ in range(MAX_CHANGES):
            # the unrolled Newton iterations of the warm start, with the step cap
            if len(S) == 3:
                out = vertex(g, G, k, None, None, n, 1.0, MAX_ITER, cap=STEP_CAP,
                             walking=True)
                if out is None:
                    return None
                n, lam, f, it = out
                its += it
                if n[0] < 0.0 or n[1] < 0.0 or n[2] < 0.0:
                    return None
                l0, l1, l2 = lam
                if l0 >= 0.0 and l1 >= 0.0 and l2 >= 0.0:
                    return n, S, its, f, lam
                # leave the face with the most negative multiplier
                if l0 <= l1 and l0 <= l2:
                    S, lam = (1, 2), (l1, l2)
                elif l1 <= l2:
                    S, lam = (0, 2), (l0, l2)
                else:
                    S, lam = (0, 1), (l0, l1)
                continue
            out = edge(g, G, k, S, n, 1.0, MAX_ITER, cap=STEP_CAP, lam=lam)
            if out is None:
                return None
            n, lam, viol, f, it = out
            its += it
            if n[0] < 0.0 or n[1] < 0.0 or n[2] < 0.0 or lam[0] < 0.0 or lam[1] < 0.0:
                return None
            if viol is None:
                return n, S, its, f, lam
            S = (0, 1, 2)
    except (ZeroDivisionError, OverflowError, ValueError):
        return None
    return None


def equal_force(g, G, k, lo, hi):
    """
    One actuator, ``min t`` s.t. ``|g_i + t a_i| <= k_i t`` and ``t`` within the limits.

    ``a_i = G_i 1``. In ``s = 1/t`` each cone is the convex quadratic inequality
    ``|g_i|^2 s^2 + 2 g_i.a_i s + |a_i|^2 - k_i^2 <= 0``; the least ``t`` is one over the
    largest feasible ``s``. Arguments as for :func:`certify`; returns ``t`` (NaN where
    infeasible).

    """
    L = max(lo[0], lo[1], lo[2])
    U = min(hi[0], hi[1], hi[2])
    if not L <= U:
        return math.nan
    s_lo = 1.0 / U if U < math.inf else 0.0
    s_hi = 1.0 / L if L > 0.0 else math.inf
    zero_ok = L <= 0.0
    (A0, A1, A2, A3, A4, A5, B0, B1, B2, B3, B4, B5, C0, C1, C2, C3, C4, C5) = G
    # per finger: g_i, a_i = G_i 1 and the slope
    for g0, g1, a0, a1, ki in ((g[0], g[1], A0 + A1 + A2, A3 + A4 + A5, k[0]),
                               (g[2], g[3], B0 + B1 + B2, B3 + B4 + B5, k[1]),
                               (g[4], g[5], C0 + C1 + C2, C3 + C4 + C5, k[2])):
        gg = g0 * g0 + g1 * g1
        ga = g0 * a0 + g1 * a1
        aa = a0 * a0 + a1 * a1 - ki * ki
        if gg > 0.0:
            disc = ga * ga - gg * aa
            if not disc >= 0.0:
                return math.nan
            # roots of gg s^2 + 2 ga s + aa, numerically stable forms
            sq = math.sqrt(disc)
            qq = -(ga + (sq if ga >= 0.0 else -sq))
            r1 = aa / qq if qq != 0.0 else 0.0
            r2 = qq / gg
            s_lo = max(s_lo, min(r1, r2))
            s_hi = min(s_hi, max(r1, r2))
            zero_ok = False
        elif not aa <= 0.0:
            return math.nan
    if not (s_lo <= s_hi and s_hi > 0.0):
        return math.nan
    if s_hi == math.inf:
        return max(0.0, L) if zero_ok else math.nan
    return max(1.0 / s_hi, L)


def cold_sum(g, G, k, lo, hi, start=None):
    """
    Cold ``min sum N`` by the walk, certified (:func:`certify`).

    Tries :func:`starts` in order, or ``start`` (3 floats) with every face and then each
    edge. Arguments as for :func:`certify`.

    Returns
    -------
    (N, f, S, iterations) or None
        The certified optimum (list), the friction there (6 floats), its active faces and
        the Newton iterations; ``None`` where the walk does not settle it (the interior
        point decides).

    """
    if start is None:
        t = equal_force(g, G, k, lo, hi)
        if t == t and 0.0 < t < math.inf:
            # the first start settles most loads: the rest only when it fails
            out = walk(g, G, k, (t, t, t), (0, 1, 2))
            if out is not None:
                N, S, it, f, lam = out
                cert = settle(k, lo, hi, S, N, f, lam)
                if cert is not None:
                    return cert, f, S, it
            tries = starts(g, k, t)[1:]
        else:
            tries = starts(g, k, t)
    else:
        start = tuple(start)
        tries = [(start, (0, 1, 2))] + [(start, S) for S in EDGES]
    for n, S in tries:
        out = walk(g, G, k, n, S)
        if out is None:
            continue
        N, S, it, f, lam = out
        cert = settle(k, lo, hi, S, N, f, lam)
        if cert is not None:
            return cert, f, S, it
    return None


def settle(k, lo, hi, S, n, f, lam, tol=1e-9):
    """
    Certify the end point of :func:`walk`: :func:`certify` without recomputing the rows.

    The faces ``S`` hold to ``tol`` relative and are off their apex, no other face and no
    force limit is violated, all at ``n`` (``f`` the friction there); the multipliers
    ``lam`` are those :func:`walk` returns, of the point one Newton step before ``n``
    (faces to ``tol / 10``, stationary to ``tol / 10`` on an edge, rows not dependent at
    a vertex): as the warm start's :func:`vertex` certifies, with the rows of the last
    evaluated point. Returns the forces (list) or ``None``.
    """
    sqrt = math.sqrt
    n0, n1, n2 = n
    scale = max(1.0, abs(n0), abs(n1), abs(n2))
    ptol = tol * scale
    # (comparisons written so that NaN fails them)
    if not (lo[0] - n0 <= ptol and lo[1] - n1 <= ptol and lo[2] - n2 <= ptol
            and n0 - hi[0] <= ptol and n1 - hi[1] <= ptol and n2 - hi[2] <= ptol):
        return None
    f0, f1, f2, f3, f4, f5 = f
    ra = sqrt(f0 * f0 + f1 * f1)
    rb = sqrt(f2 * f2 + f3 * f3)
    rc = sqrt(f4 * f4 + f5 * f5)
    va, vb, vc = ra - k[0] * n0, rb - k[1] * n1, rc - k[2] * n2
    apex = 1e-7 * scale
    if not ((-ptol <= va <= ptol and ra > apex) if 0 in S else va <= ptol):
        return None
    if not ((-ptol <= vb <= ptol and rb > apex) if 1 in S else vb <= ptol):
        return None
    if not ((-ptol <= vc <= ptol and rc > apex) if 2 in S else vc <= ptol):
        return None
    for v in lam:
        if not v >= -tol:
            return None
    return [n0, n1, n2]


def starts(g, k, t):
    """
    Start points and faces, in the order tried.

    The one-actuator solution ``t 1`` (when finite; it lies on the boundary) with the
    vertex, then the friction-free guess ``N_i = |g_i| / k_i`` (exact when the fingers do
    not interact), then ``t 1`` with each edge.

    Parameters
    ----------
    g : list of 6 floats
        ``g_ia`` finger-major (scaled).
    k : list of 3 floats
        Cone slopes.
    t : float
        The one-actuator force (NaN where that problem is infeasible).

    Returns
    -------
    list of (3-tuple, tuple)

    """
    naive = (math.sqrt(g[0] * g[0] + g[1] * g[1]) / k[0],
             math.sqrt(g[2] * g[2] + g[3] * g[3]) / k[1],
             math.sqrt(g[4] * g[4] + g[5] * g[5]) / k[2])
    out = [(naive, (0, 1, 2))]
    if t == t and 0.0 < t < math.inf:
        eq = (t, t, t)
        out = [(eq, (0, 1, 2))] + out + [(eq, S) for S in EDGES]
    return out


#: The edges (pairs of faces).
EDGES = ((0, 1), (0, 2), (1, 2))


def certify(g, G, k, lo, hi, S, n, tol=1e-9, c=(1.0, 1.0, 1.0)):
    """
    Check the KKT conditions of ``min sum N`` at ``n`` with the faces ``S`` active.

    The same certificate as :func:`grasp_friction_node._socp.fast_sum`'s: the faces of
    ``S`` hold to ``tol`` relative and are off their apex, the multipliers are
    non-negative and (on an edge) make the objective's gradient stationary, no other face
    and no force limit is violated.

    Parameters
    ----------
    g, G, k : lists of floats
        As for :func:`walk`.
    lo, hi : lists of 3 floats
        Force limits (scaled; ``hi`` may be inf).
    S : tuple of int
        The active faces (2 or 3).
    n : sequence of 3 floats
        The candidate.
    tol : float
        Relative tolerance.
    c : 3 floats
        The objective ``c.N`` (default: the total).

    Returns
    -------
    (N, f) or None
        The certified forces (list) and the friction at them (6 floats), or ``None``.

    """
    sqrt = math.sqrt
    cx, cy, cz = c
    n0, n1, n2 = n
    apex = 1e-7 * max(1.0, abs(n0), abs(n1), abs(n2))
    (A0, A1, A2, A3, A4, A5, B0, B1, B2, B3, B4, B5, C0, C1, C2, C3, C4, C5) = G
    f = friction6(g, G, n0, n1, n2)
    f0, f1, f2, f3, f4, f5 = f
    # the rows of the active faces at n (the faces' and limits' checks are settle's; the
    # rows need only that a face is off its apex, which settle checks again)
    rows = []
    if 0 in S:
        ra = sqrt(f0 * f0 + f1 * f1)
        if not ra > apex:
            return None
        u0, u1 = f0 / ra, f1 / ra
        rows.append((A0 * u0 + A3 * u1 - k[0], A1 * u0 + A4 * u1, A2 * u0 + A5 * u1))
    if 1 in S:
        rb = sqrt(f2 * f2 + f3 * f3)
        if not rb > apex:
            return None
        u0, u1 = f2 / rb, f3 / rb
        rows.append((B0 * u0 + B3 * u1, B1 * u0 + B4 * u1 - k[1], B2 * u0 + B5 * u1))
    if 2 in S:
        rc = sqrt(f4 * f4 + f5 * f5)
        if not rc > apex:
            return None
        u0, u1 = f4 / rc, f5 / rc
        rows.append((C0 * u0 + C3 * u1, C1 * u0 + C4 * u1, C2 * u0 + C5 * u1 - k[2]))
    if len(rows) == 3:
        lam = vertex_multipliers(rows, c)
        if lam is None:
            return None
    else:
        (a0, a1, a2), (b0, b1, b2) = rows
        gaa = a0 * a0 + a1 * a1 + a2 * a2
        gab = a0 * b0 + a1 * b1 + a2 * b2
        gbb = b0 * b0 + b1 * b1 + b2 * b2
        det = gaa * gbb - gab * gab
        if det == 0.0:
            return None
        idet = 1.0 / det
        ca, cb = a0 * cx + a1 * cy + a2 * cz, b0 * cx + b1 * cy + b2 * cz
        la = -(gbb * ca - gab * cb) * idet
        lb = -(gaa * cb - gab * ca) * idet
        if not (abs(cx + a0 * la + b0 * lb) <= tol and abs(cy + a1 * la + b1 * lb) <= tol
                and abs(cz + a2 * la + b2 * lb) <= tol):
            return None
        lam = (la, lb)
    N = settle(k, lo, hi, S, n, f, lam, tol)
    return None if N is None else (N, f)


def vertex(g, G, k, lo, hi, n, unit=1.0, max_iter=8, tol=1e-9, cap=None, walking=False,
           pred=None):
    """
    Solve with all three faces active by Newton's method from ``n``, and certify.

    The warm start of the 1 kHz loop, unrolled: the same iteration as :func:`_newton` for
    ``S = (0, 1, 2)`` and the same certificate as :func:`certify`. Tolerances are relative
    to ``max(unit, |N|)``: pass the load's friction scale to work in newtons unscaled.

    ``cap``: largest step relative to ``max(unit, |N|)`` (none for a warm start, which
    begins at the previous solution; :data:`STEP_CAP` for the walk). ``walking``: return
    the converged point with its multipliers, uncertified (the walk decides). ``pred``:
    the sensitivity returned by the previous solve (same grasp, units as ``g``): the start
    ``n`` is first moved by it to first order in the change of ``g``.

    Returns
    -------
    (N, f, iterations, sensitivity) or None
        The certified optimum (list), its friction (6 floats), the Newton steps and the
        data for the next call's ``pred``; when ``walking``, ``(N, lam, f, iterations)``.

    """
    sqrt = math.sqrt
    n0, n1, n2 = n
    g0, g1, g2, g3, g4, g5 = g
    (A0, A1, A2, A3, A4, A5, B0, B1, B2, B3, B4, B5, C0, C1, C2, C3, C4, C5) = G
    k0, k1, k2 = k
    if pred is not None:
        # first-order move with the load (inlined: this is the 1 kHz path): the faces'
        # residuals |f_i| + u_i . dg_i - k_i N_i, one step with the previous J^-1
        (p0, p1, p2, p3, p4, p5, u0, u1, v0, v1, w0, w1, ra, rb, rc,
         m00, m01, m02, m10, m11, m12, m20, m21, m22, idet) = pred
        ea = (ra + u0 * (g0 - p0) + u1 * (g1 - p1) - k0 * n0) * idet
        eb = (rb + v0 * (g2 - p2) + v1 * (g3 - p3) - k1 * n1) * idet
        ec = (rc + w0 * (g4 - p4) + w1 * (g5 - p5) - k2 * n2) * idet
        d0 = m00 * ea + m10 * eb + m20 * ec
        d1 = m01 * ea + m11 * eb + m21 * ec
        d2 = m02 * ea + m12 * eb + m22 * ec
        # (a far move: another grasp's or a distant load's token; not taken)
        h = 0.5 * max(unit, abs(n0), abs(n1), abs(n2))
        if abs(d0) < h and abs(d1) < h and abs(d2) < h:
            n0, n1, n2 = n0 - d0, n1 - d1, n2 - d2
    it = 0
    try:
        while True:
            it += 1
            f0 = g0 + A0 * n0 + A1 * n1 + A2 * n2
            f1 = g1 + A3 * n0 + A4 * n1 + A5 * n2
            f2 = g2 + B0 * n0 + B1 * n1 + B2 * n2
            f3 = g3 + B3 * n0 + B4 * n1 + B5 * n2
            f4 = g4 + C0 * n0 + C1 * n1 + C2 * n2
            f5 = g5 + C3 * n0 + C4 * n1 + C5 * n2
            ra = sqrt(f0 * f0 + f1 * f1)
            rb = sqrt(f2 * f2 + f3 * f3)
            rc = sqrt(f4 * f4 + f5 * f5)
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
            size = max(unit, abs(n0), abs(n1), abs(n2))
            if it > max_iter:
                return None
            e = EARLY * size
            if walking and it > 1 and -e <= ea <= e and -e <= eb <= e and -e <= ec <= e:
                s0 = (m00 + m01 + m02) * idet
                s1 = (m10 + m11 + m12) * idet
                s2 = (m20 + m21 + m22) * idet
                if s0 > 0.0 or s1 > 0.0 or s2 > 0.0:
                    it += 1
                    break
            d0 = (m00 * ea + m10 * eb + m20 * ec) * idet
            d1 = (m01 * ea + m11 * eb + m21 * ec) * idet
            d2 = (m02 * ea + m12 * eb + m22 * ec) * idet
            e = 1e-1 * tol * size
            if (it > 1 or not walking) and -e <= ea <= e and -e <= eb <= e and -e <= ec <= e:
                # the point already passes the certificate's 1e-9 (faces to 1e-10): the
                # next step is the last one, taken without another evaluation (quadratic
                # convergence leaves rounding errors). f is affine in N, so it follows
                # exactly; the rows and multipliers are those of the point before it. (A
                # warm start at an unchanged load passes at once: one evaluation.)
                n0 -= d0
                n1 -= d1
                n2 -= d2
                f0 -= A0 * d0 + A1 * d1 + A2 * d2
                f1 -= A3 * d0 + A4 * d1 + A5 * d2
                f2 -= B0 * d0 + B1 * d1 + B2 * d2
                f3 -= B3 * d0 + B4 * d1 + B5 * d2
                f4 -= C0 * d0 + C1 * d1 + C2 * d2
                f5 -= C3 * d0 + C4 * d1 + C5 * d2
                it += 1
                break
            if cap is not None:
                dm = max(abs(d0), abs(d1), abs(d2))
                if dm > cap * size:
                    sc = cap * size / dm
                    d0, d1, d2 = d0 * sc, d1 * sc, d2 * sc
            n0 -= d0
            n1 -= d1
            n2 -= d2
    except (ZeroDivisionError, OverflowError, ValueError):
        return None
    if walking:
        lam = (-(m00 + m01 + m02) * idet, -(m10 + m11 + m12) * idet,
               -(m20 + m21 + m22) * idet)
        if lam[0] >= 0.0 and lam[1] >= 0.0 and lam[2] >= 0.0 and not (
                abs(a0 * m00 + a1 * m01 + a2 * m02) > SINGULAR * sqrt(
                    (a0 * a0 + a1 * a1 + a2 * a2) * (b0 * b0 + b1 * b1 + b2 * b2)
                    * (c0 * c0 + c1 * c1 + c2 * c2))):
            return None         # dependent rows: the multipliers are rounding noise
        return [n0, n1, n2], lam, [f0, f1, f2, f3, f4, f5], it - 1
    # certificate: off the apexes, R^T lam = -1 with lam >= 0, within the limits
    if not (ra > 1e-7 * size and rb > 1e-7 * size and rc > 1e-7 * size):
        return None
    # (comparisons written so that NaN fails them)
    if not ((m00 + m01 + m02) * idet <= tol and (m10 + m11 + m12) * idet <= tol
            and (m20 + m21 + m22) * idet <= tol):
        return None
    ptol = tol * size
    if not (lo[0] - n0 <= ptol and lo[1] - n1 <= ptol and lo[2] - n2 <= ptol
            and n0 - hi[0] <= ptol and n1 - hi[1] <= ptol and n2 - hi[2] <= ptol):
        return None
    # the inverse Jacobian (of the last evaluated point, 1e-10 away) for the next start
    sens = (g0, g1, g2, g3, g4, g5, u0, u1, v0, v1, w0, w1, k0 * n0, k1 * n1, k2 * n2,
            m00, m01, m02, m10, m11, m12, m20, m21, m22, idet)
    return [n0, n1, n2], [f0, f1, f2, f3, f4, f5], it - 1, sens


def least_largest_edge(g, G, k, lo, hi, n, tol=1e-9):
    """
    Find the least largest force where one finger alone sets it on an edge, exactly.

    For the objective ``max`` the interior point can leave the first stage uncertified
    when its optimum is the lowest point of an edge for the largest finger ``j`` (two
    cones on their surfaces, the curve tangent to the plane ``N_j = t``): the second
    stage's set ``N <= t`` then has no interior and its answer moves like the square root
    of ``t``'s error. That point minimises ``N_j`` over the feasible set, a well-posed
    problem: Newton on the edge with the objective ``e_j`` and the same certificate (the
    other fingers strictly below ``N_j``). The second stage is certified too:
    ``1 + mu_a grad phi_a + mu_b grad phi_b + nu e_j = 0`` with ``mu, nu >= 0`` (least total
    given ``N_j <= t``), so the point is the lexicographic optimum (least largest, then
    least total).

    Parameters
    ----------
    g, G, k, lo, hi : lists of floats
        As for :func:`certify` (scaled).
    n : 3 floats
        The interior point's (approximate) first-stage forces.
    tol : float
        Relative tolerance.

    Returns
    -------
    list of 3 floats or None

    """
    j = max(range(3), key=lambda i: n[i])
    c = tuple(1.0 if i == j else 0.0 for i in range(3))
    try:
        for S in EDGES:
            out = _newton(g, G, k, S, tuple(n), (1.0, 1.0), c)
            if out is None or out[2] is not None or min(out[1]) < -tol:
                continue
            N = out[0]
            if max(N[i] for i in range(3) if i != j) >= N[j] * (1.0 - 1e-6):
                continue
            cert = certify(g, G, k, lo, hi, S, N, tol, c)
            if cert is not None and _least_total_at(g, G, k, S, j, cert[0], tol):
                return cert[0]
    except (ZeroDivisionError, OverflowError, ValueError):
        return None
    return None


def least_largest_alone(g, G, k, lo, hi, j):
    """
    ``'max'`` where finger ``j``'s cone alone sets the largest force: both stages, exactly.

    The friction that the other fingers' normal forces make at finger ``j`` lies along one
    direction ``m`` (the columns ``G_j[:, a]``, ``a != j``, are parallel: a property of the
    decomposition, to rounding), so ``f_j = g_j + c N_j + m (b_a N_a + b_b N_b)`` and the
    others can cancel only its part along ``m``. With ``p(N_j)`` its part across ``m``
    (affine), finger ``j`` needs ``|p(N_j)| <= k_j N_j``: ``N_j >= t`` in closed form, a lower
    bound on the largest force. At ``N_j = t`` the cone holds only where
    ``b_a N_a + b_b N_b = s`` (the value that cancels the part along ``m``): a segment of
    forces, on which the other cones (each an interval: a quadratic), the limits and
    ``N_a, N_b <= t`` leave an interval. If it is not empty, ``t`` is reached, so it is
    the least largest force, and the least total among those commands is an end of that
    interval (the total is linear along it). Returns the forces (3 floats), or ``None``
    where the premises fail (``t`` not set by the cone, a limit on ``N_j`` in the way, the
    columns not parallel, the interval empty). The interior point leaves this first
    stage uncertified (two active rows: its polish tries three or four), and the second
    stage, on a set without interior, moved like the square root of ``t``'s error.
    """
    a, b = [i for i in range(3) if i != j]
    r = 6 * j
    ga = (G[r + a], G[r + 3 + a])
    gb = (G[r + b], G[r + 3 + b])
    c = (G[r + j], G[r + 3 + j])
    na, nb = math.hypot(*ga), math.hypot(*gb)
    if not (na > 0.0 or nb > 0.0):
        return None
    if abs(ga[0] * gb[1] - ga[1] * gb[0]) > 1e-12 * na * nb:
        return None
    # m: the common direction; e across it
    m = (ga[0] / na, ga[1] / na) if na >= nb else (gb[0] / nb, gb[1] / nb)
    e = (-m[1], m[0])
    ba, bb = ga[0] * m[0] + ga[1] * m[1], gb[0] * m[0] + gb[1] * m[1]
    gj = (g[2 * j], g[2 * j + 1])
    p0, p1 = gj[0] * e[0] + gj[1] * e[1], c[0] * e[0] + c[1] * e[1]
    kj = k[j]
    if not kj > abs(p1):
        return None
    t = max(p0 / (kj - p1), -p0 / (kj + p1))
    if not (t > lo[j] and t > 0.0 and t <= hi[j]):
        return None
    # at N_j = t: b_a N_a + b_b N_b = s cancels the part along m
    s = -((gj[0] + c[0] * t) * m[0] + (gj[1] + c[1] * t) * m[1])
    # the segment: (N_a, N_b) = q + tau d
    bn = math.hypot(ba, bb)
    if not bn > 0.0:
        return None
    q = (s * ba / (bn * bn), s * bb / (bn * bn))
    d = (-bb / bn, ba / bn)
    lo_tau, hi_tau = -math.inf, math.inf
    for i, qi, di in ((a, q[0], d[0]), (b, q[1], d[1])):
        top = min(hi[i], t)
        for bound, sign in ((lo[i], 1.0), (top, -1.0)):
            # sign (q + tau d - bound) >= 0
            coef, const = sign * di, sign * (qi - bound)
            if coef > 0.0:
                lo_tau = max(lo_tau, -const / coef)
            elif coef < 0.0:
                hi_tau = min(hi_tau, -const / coef)
            elif const < 0.0:
                return None
    for i in (a, b):
        # cone i along the segment: |A + B tau| <= C + D tau
        ri = 6 * i
        Ni0 = [0.0, 0.0, 0.0]
        Ni0[j], Ni0[a], Ni0[b] = t, q[0], q[1]
        dN = [0.0, 0.0, 0.0]
        dN[a], dN[b] = d[0], d[1]
        A = [g[2 * i + h] + sum(G[ri + 3 * h + v] * Ni0[v] for v in range(3)) for h in (0, 1)]
        B = [sum(G[ri + 3 * h + v] * dN[v] for v in range(3)) for h in (0, 1)]
        C, D = k[i] * Ni0[i], k[i] * dN[i]
        iv = _cone_on_line(A, B, C, D)
        if iv is None:
            return None
        lo_tau, hi_tau = max(lo_tau, iv[0]), min(hi_tau, iv[1])
    if not lo_tau <= hi_tau:
        return None
    # the least total: N_a + N_b = q_a + q_b + tau (d_a + d_b), at an end
    tau = lo_tau if d[0] + d[1] >= 0.0 else hi_tau
    if not math.isfinite(tau):
        return None
    N = [0.0, 0.0, 0.0]
    N[j], N[a], N[b] = t, q[0] + tau * d[0], q[1] + tau * d[1]
    return N


def _cone_on_line(A, B, C, D):
    """
    Return the interval of ``tau`` with ``|A + B tau| <= C + D tau`` (2-vectors, floats).

    The cone pulled back to a line is convex: an interval, maybe unbounded, or ``None``
    where empty. From ``(B.B - D^2) tau^2 + 2 (A.B - C D) tau + (A.A - C^2) <= 0``
    (the squares) with ``C + D tau >= 0`` (the right nappe).
    """
    qa = B[0] * B[0] + B[1] * B[1] - D * D
    qb = 2.0 * (A[0] * B[0] + A[1] * B[1] - C * D)
    qc = A[0] * A[0] + A[1] * A[1] - C * C
    half = (-C / D, math.inf) if D > 0.0 else (-math.inf, -C / D) if D < 0.0 else (
        (-math.inf, math.inf) if C >= 0.0 else None)
    if half is None:
        return None
    disc = qb * qb - 4.0 * qa * qc
    if qa == 0.0:
        pieces = ([(-math.inf, -qc / qb)] if qb > 0.0 else [(-qc / qb, math.inf)] if qb < 0.0
                  else [(-math.inf, math.inf)] if qc <= 0.0 else [])
    elif disc < 0.0:
        pieces = [] if qa > 0.0 else [(-math.inf, math.inf)]
    else:
        root = math.sqrt(disc)
        # (the two roots without cancellation)
        w = -0.5 * (qb + math.copysign(root, qb))
        r1, r2 = (w / qa, qc / w) if w != 0.0 else (0.0, 0.0)
        r1, r2 = min(r1, r2), max(r1, r2)
        pieces = [(r1, r2)] if qa > 0.0 else [(-math.inf, r1), (r2, math.inf)]
    out = [(max(p0, half[0]), min(p1, half[1])) for p0, p1 in pieces]
    out = [iv for iv in out if iv[0] <= iv[1]]
    if len(out) != 1:
        return None         # (empty, or two pieces from rounding: not taken)
    return out[0]


def _least_total_at(g, G, k, S, j, N, tol):
    """Whether ``N`` (faces ``S`` active, ``N_j = t``) is a KKT point of ``min sum N``."""
    rows = []
    for i in S:
        b = 6 * i
        f0 = g[2 * i] + G[b] * N[0] + G[b + 1] * N[1] + G[b + 2] * N[2]
        f1 = g[2 * i + 1] + G[b + 3] * N[0] + G[b + 4] * N[1] + G[b + 5] * N[2]
        r = math.sqrt(f0 * f0 + f1 * f1)
        u0, u1 = f0 / r, f1 / r
        row = [G[b] * u0 + G[b + 3] * u1, G[b + 1] * u0 + G[b + 4] * u1,
               G[b + 2] * u0 + G[b + 5] * u1]
        row[i] -= k[i]
        rows.append(row)
    rows.append([1.0 if i == j else 0.0 for i in range(3)])
    mu = vertex_multipliers(rows)
    return mu is not None and min(mu) >= -tol


def edge_warm(g, G, k, lo, hi, S, n, unit=1.0, max_iter=8, tol=1e-9, pred=None):
    """
    Solve with the two faces ``S`` active by Newton's method from ``n``, and certify.

    The warm start of the 1 kHz loop when one finger has friction to spare. The edge's
    lowest point solves three equations in ``N``: the two faces ``phi_a = phi_b = 0`` and
    ``h = (grad phi_a x grad phi_b) . 1 = 0`` (the objective's gradient in the plane of the
    faces' gradients, so that it is stationary along the curve), whose gradient
    ``grad h = s_a q_a + s_b q_b`` follows from the faces' Hessians ``q_i q_i^T / r_i``
    (``s_a = q_a . (grad phi_b x 1) / r_a``, ``s_b = q_b . (1 x grad phi_a) / r_b``). Newton
    on that square system is the vertex's 3x3 step (Cramer's rule) with ``h`` for the third
    face: no multipliers, a quarter fewer flops than the Lagrange-Newton step of
    :func:`edge`, the same quadratic rate. The certificate is :func:`certify`'s, with the
    faces and the least-squares multipliers' stationarity to 1e-10 instead of 1e-9 (taken
    at the last evaluated point; the multipliers non-negative, off the apexes, the third
    face and the limits at the end point). Tolerances are relative to
    ``max(unit, |N|)``. ``pred``: the step data returned by the previous solve on these
    faces: the start is first moved to first order in the change of ``g`` (as in
    :func:`vertex`, with ``dh = s_a u_a^perp . dg_a + s_b u_b^perp . dg_b``).

    Returns
    -------
    (N, f, iterations, sensitivity) or None
        The certified optimum (list), its friction (6 floats), the Newton steps and the
        data for the next call's ``pred``.

    """
    sqrt = math.sqrt
    ia, ib = S
    ic = 3 - ia - ib
    ka, kb, kc = k[ia], k[ib], k[ic]
    # the slopes as vectors (the gradient of face a is G_a^T u_a - ka e_ia)
    ka0, ka1, ka2 = (ka if ia == 0 else 0.0), (ka if ia == 1 else 0.0), (ka if ia == 2 else 0.0)
    kb0, kb1, kb2 = (kb if ib == 0 else 0.0), (kb if ib == 1 else 0.0), (kb if ib == 2 else 0.0)
    ga0, ga1, gb0, gb1 = g[2 * ia], g[2 * ia + 1], g[2 * ib], g[2 * ib + 1]
    A0, A1, A2, A3, A4, A5 = G[6 * ia:6 * ia + 6]
    B0, B1, B2, B3, B4, B5 = G[6 * ib:6 * ib + 6]
    n0, n1, n2 = n
    if pred is not None:
        # first-order move with the load (the 1 kHz path): the residuals' change, one
        # step with the previous inverse Jacobian
        (pa0, pa1, pb0, pb1, ua0, ua1, ub0, ub1, ra, rb, sa, sb,
         m00, m01, m02, m10, m11, m12, m20, m21, m22, idet) = pred
        da0, da1, db0, db1 = ga0 - pa0, ga1 - pa1, gb0 - pb0, gb1 - pb1
        ea = (ra + ua0 * da0 + ua1 * da1 - ka0 * n0 - ka1 * n1 - ka2 * n2) * idet
        eb = (rb + ub0 * db0 + ub1 * db1 - kb0 * n0 - kb1 * n1 - kb2 * n2) * idet
        ec = (sa * (ua0 * da1 - ua1 * da0) + sb * (ub0 * db1 - ub1 * db0)) * idet
        d0 = m00 * ea + m10 * eb + m20 * ec
        d1 = m01 * ea + m11 * eb + m21 * ec
        d2 = m02 * ea + m12 * eb + m22 * ec
        # (a far move: another grasp's or a distant load's token; not taken)
        h = 0.5 * max(unit, abs(n0), abs(n1), abs(n2))
        if abs(d0) < h and abs(d1) < h and abs(d2) < h:
            n0, n1, n2 = n0 - d0, n1 - d1, n2 - d2
    it = 0
    try:
        while True:
            it += 1
            fa0 = ga0 + A0 * n0 + A1 * n1 + A2 * n2
            fa1 = ga1 + A3 * n0 + A4 * n1 + A5 * n2
            fb0 = gb0 + B0 * n0 + B1 * n1 + B2 * n2
            fb1 = gb1 + B3 * n0 + B4 * n1 + B5 * n2
            ra = sqrt(fa0 * fa0 + fa1 * fa1)
            rb = sqrt(fb0 * fb0 + fb1 * fb1)
            ua0, ua1 = fa0 / ra, fa1 / ra
            ub0, ub1 = fb0 / rb, fb1 / rb
            a0 = A0 * ua0 + A3 * ua1 - ka0
            a1 = A1 * ua0 + A4 * ua1 - ka1
            a2 = A2 * ua0 + A5 * ua1 - ka2
            b0 = B0 * ub0 + B3 * ub1 - kb0
            b1 = B1 * ub0 + B4 * ub1 - kb1
            b2 = B2 * ub0 + B5 * ub1 - kb2
            ea = ra - ka0 * n0 - ka1 * n1 - ka2 * n2
            eb = rb - kb0 * n0 - kb1 * n1 - kb2 * n2
            # h = a . (b x 1) and its gradient
            x0, x1, x2 = b1 - b2, b2 - b0, b0 - b1          # b x 1
            y0, y1, y2 = a2 - a1, a0 - a2, a1 - a0          # 1 x a
            ec = a0 * x0 + a1 * x1 + a2 * x2
            qa0, qa1, qa2 = A3 * ua0 - A0 * ua1, A4 * ua0 - A1 * ua1, A5 * ua0 - A2 * ua1
            qb0, qb1, qb2 = B3 * ub0 - B0 * ub1, B4 * ub0 - B1 * ub1, B5 * ub0 - B2 * ub1
            sa = (qa0 * x0 + qa1 * x1 + qa2 * x2) / ra
            sb = (qb0 * y0 + qb1 * y1 + qb2 * y2) / rb
            c0, c1, c2 = sa * qa0 + sb * qb0, sa * qa1 + sb * qb1, sa * qa2 + sb * qb2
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
            if it > max_iter:
                return None
            size = max(unit, abs(n0), abs(n1), abs(n2))
            e = 1e-1 * tol * size
            last = False
            if -e <= ea <= e and -e <= eb <= e:
                # the least-squares multipliers and their stationarity residual: where
                # both pass, the next step is the last one (no evaluation after it, as
                # in vertex; it leaves rounding errors)
                gaa = a0 * a0 + a1 * a1 + a2 * a2
                gab = a0 * b0 + a1 * b1 + a2 * b2
                gbb = b0 * b0 + b1 * b1 + b2 * b2
                jdet = 1.0 / (gaa * gbb - gab * gab)
                ca, cb = a0 + a1 + a2, b0 + b1 + b2
                la = -(gbb * ca - gab * cb) * jdet
                lb = -(gaa * cb - gab * ca) * jdet
                st = 1e-1 * tol
                last = (-st <= 1.0 + a0 * la + b0 * lb <= st
                        and -st <= 1.0 + a1 * la + b1 * lb <= st
                        and -st <= 1.0 + a2 * la + b2 * lb <= st)
            n0 -= (m00 * ea + m10 * eb + m20 * ec) * idet
            n1 -= (m01 * ea + m11 * eb + m21 * ec) * idet
            n2 -= (m02 * ea + m12 * eb + m22 * ec) * idet
            if last:
                break
    except (ZeroDivisionError, OverflowError, ValueError):
        return None
    f = friction6(g, G, n0, n1, n2)
    fc0, fc1 = f[2 * ic], f[2 * ic + 1]
    third = sqrt(fc0 * fc0 + fc1 * fc1) - kc * (n0 if ic == 0 else n1 if ic == 1 else n2)
    # certificate: off the apexes, lam >= 0, the third cone and the limits hold
    if not (ra > 1e-7 * size and rb > 1e-7 * size and la >= -tol and lb >= -tol):
        return None
    ptol = tol * size
    if not third <= ptol:
        return None
    if not (lo[0] - n0 <= ptol and lo[1] - n1 <= ptol and lo[2] - n2 <= ptol
            and n0 - hi[0] <= ptol and n1 - hi[1] <= ptol and n2 - hi[2] <= ptol):
        return None
    # the last evaluated point's step data (1e-10 away) for the next start
    sens = (ga0, ga1, gb0, gb1, ua0, ua1, ub0, ub1, ka0 * n0 + ka1 * n1 + ka2 * n2,
            kb0 * n0 + kb1 * n1 + kb2 * n2, sa, sb,
            m00, m01, m02, m10, m11, m12, m20, m21, m22, idet)
    return [n0, n1, n2], f, it, sens


def edge(g, G, k, S, n, unit=1.0, max_iter=8, tol=1e-9, cap=None, lam=None):
    """
    Walk along the edge of the two faces ``S`` from ``n`` by Newton's method.

    The edge step of :func:`_newton` (least-norm step back to the curve plus a Lagrange-
    Newton step along it, the Hessian weighted by the multipliers), unrolled, with the step
    cap of :func:`vertex` and steps that keep each force above ``1 - KEEPX`` of its value;
    a concave model along the edge (a negative multiplier far from the lowest point) is
    replaced by the convex one (``|lam|``). Tolerances are relative to ``max(unit, |N|)``;
    ``lam``: the multipliers to start from (default: least squares at ``n``). The warm
    start's edge is :func:`edge_warm`. The result is uncertified: :func:`settle` decides.

    Returns
    -------
    (N, lam, violated, f, iterations) or None
        The converged point, its multipliers in the order of ``S`` (least squares, at the
        point before the last step, where their stationarity residual was below
        ``tol / 10``), the third face if the point lies outside it (else ``None``), the
        friction there (6 floats) and the Newton steps; ``None`` where it does not converge.

    """
    sqrt = math.sqrt
    ia, ib = S
    ic = 3 - ia - ib
    ka, kb, kc = k[ia], k[ib], k[ic]
    # the slopes as vectors (row a of the faces' gradients is G_a^T u_a - ka e_ia)
    ka0, ka1, ka2 = (ka if ia == 0 else 0.0), (ka if ia == 1 else 0.0), (ka if ia == 2 else 0.0)
    kb0, kb1, kb2 = (kb if ib == 0 else 0.0), (kb if ib == 1 else 0.0), (kb if ib == 2 else 0.0)
    ga0, ga1, gb0, gb1 = g[2 * ia], g[2 * ia + 1], g[2 * ib], g[2 * ib + 1]
    A0, A1, A2, A3, A4, A5 = G[6 * ia:6 * ia + 6]
    B0, B1, B2, B3, B4, B5 = G[6 * ib:6 * ib + 6]
    n0, n1, n2 = n
    la, lb = (None, None) if lam is None else lam
    it = 0
    try:
        while True:
            it += 1
            fa0 = ga0 + A0 * n0 + A1 * n1 + A2 * n2
            fa1 = ga1 + A3 * n0 + A4 * n1 + A5 * n2
            fb0 = gb0 + B0 * n0 + B1 * n1 + B2 * n2
            fb1 = gb1 + B3 * n0 + B4 * n1 + B5 * n2
            ra = sqrt(fa0 * fa0 + fa1 * fa1)
            rb = sqrt(fb0 * fb0 + fb1 * fb1)
            ua0, ua1 = fa0 / ra, fa1 / ra
            ub0, ub1 = fb0 / rb, fb1 / rb
            a0 = A0 * ua0 + A3 * ua1 - ka0
            a1 = A1 * ua0 + A4 * ua1 - ka1
            a2 = A2 * ua0 + A5 * ua1 - ka2
            b0 = B0 * ub0 + B3 * ub1 - kb0
            b1 = B1 * ub0 + B4 * ub1 - kb1
            b2 = B2 * ub0 + B5 * ub1 - kb2
            ea = ra - ka0 * n0 - ka1 * n1 - ka2 * n2
            eb = rb - kb0 * n0 - kb1 * n1 - kb2 * n2
            gaa = a0 * a0 + a1 * a1 + a2 * a2
            gab = a0 * b0 + a1 * b1 + a2 * b2
            gbb = b0 * b0 + b1 * b1 + b2 * b2
            idet = 1.0 / (gaa * gbb - gab * gab)
            ca, cb = a0 + a1 + a2, b0 + b1 + b2
            size = max(unit, abs(n0), abs(n1), abs(n2))
            if la is None:      # least-squares multipliers at the start
                la = -(gbb * ca - gab * cb) * idet
                lb = -(gaa * cb - gab * ca) * idet
            if it > max_iter:
                return None
            # as in vertex: where the point passes the certificate already, the next
            # step is the last one (no evaluation after it; it leaves rounding errors)
            last = False
            etol = 1e-1 * tol * size
            if it > 1 and -etol <= ea <= etol and -etol <= eb <= etol:
                # stationarity residual of the least-squares multipliers
                sa = -(gbb * ca - gab * cb) * idet
                sb = -(gaa * cb - gab * ca) * idet
                st = 1e-1 * tol
                last = (-st <= 1.0 + a0 * sa + b0 * sb <= st
                        and -st <= 1.0 + a1 * sa + b1 * sb <= st
                        and -st <= 1.0 + a2 * sa + b2 * sb <= st)
                if last:
                    # certificate-grade multipliers (stationary to 1e-10, 1e-10 away)
                    last = (sa, sb)
            ya = -(gbb * ea - gab * eb) * idet
            yb = -(gaa * eb - gab * ea) * idet
            p0, p1, p2 = a0 * ya + b0 * yb, a1 * ya + b1 * yb, a2 * ya + b2 * yb
            z0 = a1 * b2 - a2 * b1
            z1 = a2 * b0 - a0 * b2
            z2 = a0 * b1 - a1 * b0
            # Hessian of the Lagrangian: la q_a q_a^T / r_a + lb q_b q_b^T / r_b
            qa0, qa1, qa2 = A3 * ua0 - A0 * ua1, A4 * ua0 - A1 * ua1, A5 * ua0 - A2 * ua1
            qb0, qb1, qb2 = B3 * ub0 - B0 * ub1, B4 * ub0 - B1 * ub1, B5 * ub0 - B2 * ub1
            wa, wb = la / ra, lb / rb
            qaz = qa0 * z0 + qa1 * z1 + qa2 * z2
            qap = qa0 * p0 + qa1 * p1 + qa2 * p2
            qbz = qb0 * z0 + qb1 * z1 + qb2 * z2
            qbp = qb0 * p0 + qb1 * p1 + qb2 * p2
            zhz = wa * qaz * qaz + wb * qbz * qbz
            if not zhz > 0.0:
                # far from the edge's lowest point a multiplier can be negative, the
                # model along the edge concave: take the convex one (|lam|) instead
                wa, wb = abs(wa), abs(wb)
                zhz = wa * qaz * qaz + wb * qbz * qbz
            zhp = wa * qaz * qap + wb * qbz * qbp
            if not zhz > 0.0:
                return None
            alpha = -(z0 + z1 + z2 + zhp) / zhz
            d0, d1, d2 = p0 + alpha * z0, p1 + alpha * z1, p2 + alpha * z2
            if cap is not None:
                dm = max(abs(d0), abs(d1), abs(d2))
                if dm > cap * size:
                    sc = cap * size / dm
                    d0, d1, d2 = d0 * sc, d1 * sc, d2 * sc
            sc = 1.0
            # (only positive forces: at 0 the bound would stall the walk)
            if n0 > 0.0 and d0 < -KEEPX * n0:
                sc = -KEEPX * n0 / d0
            if n1 > 0.0 and d1 < -KEEPX * n1:
                sc = min(sc, -KEEPX * n1 / d1)
            if n2 > 0.0 and d2 < -KEEPX * n2:
                sc = min(sc, -KEEPX * n2 / d2)
            if sc < 1.0:
                d0, d1, d2 = d0 * sc, d1 * sc, d2 * sc
            # the multipliers of the Newton step (Lagrange-Newton)
            ha = wa * (qap + alpha * qaz)
            hb = wb * (qbp + alpha * qbz)
            e0 = 1.0 + ha * qa0 + hb * qb0
            e1 = 1.0 + ha * qa1 + hb * qb1
            e2 = 1.0 + ha * qa2 + hb * qb2
            ca = a0 * e0 + a1 * e1 + a2 * e2
            cb = b0 * e0 + b1 * e1 + b2 * e2
            la = -(gbb * ca - gab * cb) * idet
            lb = -(gaa * cb - gab * ca) * idet
            n0 += d0
            n1 += d1
            n2 += d2
            if last:
                it += 1
                break
    except (ZeroDivisionError, OverflowError, ValueError):
        return None
    f = friction6(g, G, n0, n1, n2)
    fc0, fc1 = f[2 * ic], f[2 * ic + 1]
    third = sqrt(fc0 * fc0 + fc1 * fc1) - kc * (n0 if ic == 0 else n1 if ic == 1 else n2)
    # (ia, ib) = S: the multipliers in the order of S (the least-squares ones of the last
    # check, which :func:`settle` takes as the certificate's)
    return [n0, n1, n2], last, (ic if third > 1e-12 * size else None), f, it - 1
