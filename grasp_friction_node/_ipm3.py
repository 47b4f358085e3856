"""
A lean interior-point method for ``min sum N`` with three 3-D friction cones.

The cold solver of the grip problem (:mod:`grasp_friction_node.grip`), scaled so that the
load's friction is of order one:

    minimise  N_1 + N_2 + N_3   s.t.  s_i = (k_i N_i, g_i + G_i N) in Q^3,  rows on N,

with ``Q^3`` the second-order cone ``{s : s_0 >= |(s_1, s_2)|}`` and the rows
``lo_j <= N_j <= hi_j``. It is the primal-dual method of Nesterov and Todd with Mehrotra's
predictor-corrector (as in CVXOPT's ``coneqp``, specialised): per iteration one 3x3
Cholesky factor, two solves, all cone algebra in closed form, straight-line arithmetic
on Python floats (one grasp; a batch uses the general ``ipm`` of ``_socp``, faster on
arrays).

Notation: ``W_i`` is the Nesterov-Todd scaling of cone ``i`` (``W_i z_i = W_i^-1 s_i =
lam_i``), ``M_i = W_i^-1 A_i`` with ``A_i`` the cone's 3x3 map of ``N``, and the Newton
system is ``(sum M_i^T M_i) dN = rhs``; directions live in the scaled space, where the
step to the cone boundary is the root of one quadratic.

"""

import math

#: Relative accuracy (gap and residuals) at which the method stops; the active-set
#: polish then makes the answer exact.
TOL = 1e-7
#: Iterations after which :func:`solve` calls its ``probe``. On 146 random grasps that the
#: walk leaves to this method, the guessed active set certifies after 4 iterations for a
#: quarter of them and after 6 or 8 for most of the rest, where the iterates need 7-15 to
#: converge: the probes save about a third of the iterations.
PROBE_AT = (4, 6, 8)
#: No probe where ``|A^T z| <= PROBE_FARKAS (-b.z)``. Near a feasible problem's optimum
#: ``A^T z = 1`` and ``-b.z`` is the least total, so the ratio is about ``1 / total`` (above
#: 0.05 on those grasps); on infeasible ones it falls to 1e-3 and below within 6 iterations.
PROBE_FARKAS = 1e-2


def _sqrt(v):
    return math.sqrt(v) if v > 0.0 else 0.0


def _step(l0, l1, l2, d0, d1, d2):
    """Largest ``alpha`` with ``l + alpha d`` in ``Q^3`` (``l`` interior)."""
    a = d0 * d0 - d1 * d1 - d2 * d2
    b = l0 * d0 - l1 * d1 - l2 * d2
    c = l0 * l0 - l1 * l1 - l2 * l2
    disc = b * b - a * c
    if a < 0.0 or (b < 0.0 and disc >= 0.0):
        den = (math.sqrt(disc) if disc > 0.0 else 0.0) - b
        return c / den if den > 0.0 else 0.0
    return math.inf


def _lstep(v, d):
    return -v / d if d < 0.0 else math.inf


def solve(g, G, k, rows, *, tol=TOL, max_iter=30, probe=None):
    """
    Run the interior-point method on one grasp.

    Parameters
    ----------
    g : list of 6 floats
        ``g_ia``, finger-major: friction of finger ``i`` at ``N = 0`` on tangent axis ``a``.
    G : list of 18 floats
        ``G_iaj = d f_ia / d N_j`` at index ``6 i + 3 a + j``.
    k : list of 3 floats
        Cone slopes ``mu_i / s``.
    rows : list of (j, sign, offset)
        Linear rows ``sign * N_j + offset >= 0``: the force limits
        that can bind (``lo_j > 0``, finite ``hi_j``).
    tol : float
        Stop when the gap and residuals are below ``tol`` relative to the problem's scale.
    max_iter : int
        Iteration limit.
    probe : callable or None
        Called as ``probe(N, z, zl, sl)`` after the iterations in :data:`PROBE_AT`; a
        true result ends the method (status 2). For the caller's Newton polish with its
        certificate, which settles most problems long before the iterates converge.

    Returns
    -------
    N : list of 3 floats
        The last iterate.
    z : list of 9 floats
        Cone multipliers, finger-major (``z_i0, z_i1, z_i2``).
    s : list of 9 floats
        Cone slacks, same layout.
    zl, sl : lists of floats
        Multipliers and slacks of ``rows``.
    status : float
        1 converged, -1 certified infeasible (a Farkas ray found), 0 neither yet, -2
        lost to rounding (a float division by zero), 2 settled by ``probe``.
    iterations : int
    err : float
        The last relative KKT error.

    """
    sqrt = _sqrt
    nl = len(rows)
    nu = 3 + nl                         # barrier degree: one per cone and per row
    # start: N with each finger's own friction inside its cone, s shifted into the cone
    n = [1.0, 1.0, 1.0]
    for i in range(3):
        n[i] = n[i] + (abs(g[2 * i]) + abs(g[2 * i + 1])) / k[i]
    s = [None] * 9
    z = [None] * 9
    for i in range(3):
        b = 6 * i
        s1 = g[2 * i] + G[b] * n[0] + G[b + 1] * n[1] + G[b + 2] * n[2]
        s2 = g[2 * i + 1] + G[b + 3] * n[0] + G[b + 4] * n[1] + G[b + 5] * n[2]
        s0 = k[i] * n[i]
        shift = max(sqrt(s1 * s1 + s2 * s2) - s0, 0.0) + 1.0
        s[3 * i], s[3 * i + 1], s[3 * i + 2] = s0 + shift, s1, s2
        z[3 * i], z[3 * i + 1], z[3 * i + 2] = 1.0, 0.0, 0.0
    sl, zl = [], []
    for (j, sg, off) in rows:
        v = sg * n[j] + off
        sl.append(max(v, 0.0) + 1.0)
        zl.append(1.0)
    try:
        return _loop(g, G, k, rows, n, s, z, sl, zl, nl, nu, tol, max_iter, probe)
    except (ZeroDivisionError, ValueError, OverflowError):
        return n, z, s, zl, sl, -2.0, max_iter, math.inf


def _loop(g, G, k, rows, n, s, z, sl, zl, nl, nu, tol, max_iter, probe):
    sqrt, step, lstep = _sqrt, _step, _lstep
    status = 0.0
    it = 0
    for it in range(1, max_iter + 1):
        n0, n1, n2 = n
        # residuals: rd = c - sum A^T z (c = 1), rp = A N + b - s; gap
        rd0 = rd1 = rd2 = 1.0
        rp = [None] * 9
        gap = 0.0
        for i in range(3):
            b = 6 * i
            z0, z1, z2 = z[3 * i], z[3 * i + 1], z[3 * i + 2]
            rd0 = rd0 - (G[b] * z1 + G[b + 3] * z2)
            rd1 = rd1 - (G[b + 1] * z1 + G[b + 4] * z2)
            rd2 = rd2 - (G[b + 2] * z1 + G[b + 5] * z2)
            if i == 0:
                rd0 = rd0 - k[0] * z0
            elif i == 1:
                rd1 = rd1 - k[1] * z0
            else:
                rd2 = rd2 - k[2] * z0
            s0, s1, s2 = s[3 * i], s[3 * i + 1], s[3 * i + 2]
            rp[3 * i] = k[i] * n[i] - s0
            rp[3 * i + 1] = g[2 * i] + G[b] * n0 + G[b + 1] * n1 + G[b + 2] * n2 - s1
            rp[3 * i + 2] = g[2 * i + 1] + G[b + 3] * n0 + G[b + 4] * n1 + G[b + 5] * n2 - s2
            gap = gap + s0 * z0 + s1 * z1 + s2 * z2
        rpl = []
        for r_, (j, sg, off) in enumerate(rows):
            if j == 0:
                rd0 = rd0 - sg * zl[r_]
            elif j == 1:
                rd1 = rd1 - sg * zl[r_]
            else:
                rd2 = rd2 - sg * zl[r_]
            rpl.append(sg * n[j] + off - sl[r_])
            gap = gap + sl[r_] * zl[r_]
        # stopping test, relative to the objective's scale
        scale = 1.0 + abs(n0 + n1 + n2)
        pres = abs(rp[0])
        for v in rp[1:]:
            pres = max(pres, abs(v))
        for v in rpl:
            pres = max(pres, abs(v))
        dres = max(max(abs(rd0), abs(rd1)), abs(rd2))
        err = max(max(pres / scale, dres), gap / scale)
        # a Farkas ray: -b.z > 0 with A^T z ~ 0 proves the cones infeasible
        bz = 0.0
        zn = 0.0
        for i in range(3):
            bz = bz + g[2 * i] * z[3 * i + 1] + g[2 * i + 1] * z[3 * i + 2]
            zn = zn + z[3 * i]
        for r_, (j, sg, off) in enumerate(rows):
            bz = bz + off * zl[r_]
            zn = zn + zl[r_]
        # A^T z = 1 - rd; a ray needs |A^T z| << -b.z
        atz = max(max(abs(1.0 - rd0), abs(1.0 - rd1)), abs(1.0 - rd2))
        if err <= tol:
            status = 1.0
            break
        if bz < 0.0 and atz <= 1e-7 * (-bz):
            status = -1.0
            break
        if not err < math.inf:
            status = -2.0
            break
        # the probe, after PROBE_AT iterations (not where the iterates head for a Farkas
        # ray: an infeasible problem's probe fails)
        if (probe is not None and it - 1 in PROBE_AT
                and not (bz < 0.0 and atz <= PROBE_FARKAS * (-bz)) and probe(n, z, zl, sl)):
            return n, z, s, zl, sl, 2.0, it - 1, err
        mu = gap / nu
        # Nesterov-Todd scaling per cone: wbar (det 1), eta; lam = W^-1 s
        W = []
        M = []
        lam = []
        for i in range(3):
            s0, s1, s2 = s[3 * i], s[3 * i + 1], s[3 * i + 2]
            z0, z1, z2 = z[3 * i], z[3 * i + 1], z[3 * i + 2]
            ds = sqrt(s0 * s0 - s1 * s1 - s2 * s2)
            dz = sqrt(z0 * z0 - z1 * z1 - z2 * z2)
            ids, idz = 1.0 / ds, 1.0 / dz
            sb0, sb1, sb2 = s0 * ids, s1 * ids, s2 * ids
            zb0, zb1, zb2 = z0 * idz, z1 * idz, z2 * idz
            gam = sqrt(0.5 * (1.0 + sb0 * zb0 + sb1 * zb1 + sb2 * zb2))
            ig = 0.5 / gam
            w0, w1, w2 = (sb0 + zb0) * ig, (sb1 - zb1) * ig, (sb2 - zb2) * ig
            eta = sqrt(ds * idz)
            ie = 1.0 / eta
            c1 = 1.0 / (1.0 + w0)
            W.append((w0, w1, w2, eta, ie, c1))
            # lam = W^-1 s
            a_ = w1 * s1 + w2 * s2
            t_ = a_ * c1 - s0
            lam.append(((w0 * s0 - a_) * ie, (s1 + w1 * t_) * ie, (s2 + w2 * t_) * ie))
            # M = W^-1 A, columns j: A e_j = (k_i [i == j], G_i0j, G_i1j)
            b = 6 * i
            cols = []
            for j in range(3):
                v1, v2 = G[b + j], G[b + 3 + j]
                a_ = w1 * v1 + w2 * v2
                if j == i:
                    v0 = k[i]
                    t_ = a_ * c1 - v0
                    cols.append(((w0 * v0 - a_) * ie, (v1 + w1 * t_) * ie, (v2 + w2 * t_) * ie))
                else:
                    t_ = a_ * c1
                    cols.append((-a_ * ie, (v1 + w1 * t_) * ie, (v2 + w2 * t_) * ie))
            M.append(cols)
        # H = sum M^T M (+ rows), Cholesky
        h00 = h01 = h02 = h11 = h12 = h22 = 0.0
        for i in range(3):
            (a0, a1, a2), (b0, b1, b2), (c0, c1_, c2) = M[i]
            h00 = h00 + a0 * a0 + a1 * a1 + a2 * a2
            h01 = h01 + a0 * b0 + a1 * b1 + a2 * b2
            h02 = h02 + a0 * c0 + a1 * c1_ + a2 * c2
            h11 = h11 + b0 * b0 + b1 * b1 + b2 * b2
            h12 = h12 + b0 * c0 + b1 * c1_ + b2 * c2
            h22 = h22 + c0 * c0 + c1_ * c1_ + c2 * c2
        wl, laml = [], []
        for r_, (j, sg, off) in enumerate(rows):
            w = sqrt(sl[r_] / zl[r_])
            wl.append(w)
            laml.append(sqrt(sl[r_] * zl[r_]))
            iw2 = 1.0 / (w * w)
            if j == 0:
                h00 = h00 + iw2
            elif j == 1:
                h11 = h11 + iw2
            else:
                h22 = h22 + iw2
        l00 = sqrt(h00)
        i00 = 1.0 / l00
        l10 = h01 * i00
        l20 = h02 * i00
        l11 = sqrt(h11 - l10 * l10)
        i11 = 1.0 / l11
        l21 = (h12 - l20 * l10) * i11
        l22 = sqrt(h22 - l20 * l20 - l21 * l21)
        i22 = 1.0 / l22
        # p = W^-1 rp (per cone), then two solves
        p = []
        for i in range(3):
            w0, w1, w2, eta, ie, c1 = W[i]
            r0, r1, r2 = rp[3 * i], rp[3 * i + 1], rp[3 * i + 2]
            a_ = w1 * r1 + w2 * r2
            t_ = a_ * c1 - r0
            p.append(((w0 * r0 - a_) * ie, (r1 + w1 * t_) * ie, (r2 + w2 * t_) * ie))
        pl = [rpl[r_] / wl[r_] for r_ in range(nl)]

        def direction(q, ql):
            # u = q - p; rhs = sum M^T u - rd; dN = H^-1 rhs; ds~ = M dN + p, dz~ = u - M dN
            r0, r1, r2 = -rd0, -rd1, -rd2
            us = []
            for i in range(3):
                (a0, a1, a2), (b0, b1, b2), (c0, c1_, c2) = M[i]
                u0, u1, u2 = q[i][0] - p[i][0], q[i][1] - p[i][1], q[i][2] - p[i][2]
                us.append((u0, u1, u2))
                r0 = r0 + a0 * u0 + a1 * u1 + a2 * u2
                r1 = r1 + b0 * u0 + b1 * u1 + b2 * u2
                r2 = r2 + c0 * u0 + c1_ * u1 + c2 * u2
            uls = []
            for r_, (j, sg, off) in enumerate(rows):
                u = ql[r_] - pl[r_]
                uls.append(u)
                if j == 0:
                    r0 = r0 + sg * u / wl[r_]
                elif j == 1:
                    r1 = r1 + sg * u / wl[r_]
                else:
                    r2 = r2 + sg * u / wl[r_]
            y0 = r0 * i00
            y1 = (r1 - l10 * y0) * i11
            y2 = (r2 - l20 * y0 - l21 * y1) * i22
            d2 = y2 * i22
            d1 = (y1 - l21 * d2) * i11
            d0 = (y0 - l10 * d1 - l20 * d2) * i00
            dS, dZ = [], []
            for i in range(3):
                (a0, a1, a2), (b0, b1, b2), (c0, c1_, c2) = M[i]
                m0 = a0 * d0 + b0 * d1 + c0 * d2
                m1 = a1 * d0 + b1 * d1 + c1_ * d2
                m2 = a2 * d0 + b2 * d1 + c2 * d2
                u0, u1, u2 = us[i]
                dS.append((m0 + p[i][0], m1 + p[i][1], m2 + p[i][2]))
                dZ.append((u0 - m0, u1 - m1, u2 - m2))
            dSl, dZl = [], []
            for r_, (j, sg, off) in enumerate(rows):
                m = sg * (d0 if j == 0 else d1 if j == 1 else d2) / wl[r_]
                dSl.append(m + pl[r_])
                dZl.append(uls[r_] - m)
            return (d0, d1, d2), dS, dZ, dSl, dZl

        def steplen(dS, dZ, dSl, dZl):
            a = math.inf
            for i in range(3):
                l0, l1, l2 = lam[i]
                a = min(a, step(l0, l1, l2, *dS[i]))
                a = min(a, step(l0, l1, l2, *dZ[i]))
            for r_ in range(nl):
                a = min(a, lstep(laml[r_], dSl[r_]))
                a = min(a, lstep(laml[r_], dZl[r_]))
            return a

        # predictor (affine scaling): q = -lam
        qa = [(-l0, -l1, -l2) for (l0, l1, l2) in lam]
        qla = [-v for v in laml]
        dNa, dSa, dZa, dSla, dZla = direction(qa, qla)
        aa = min(steplen(dSa, dZa, dSla, dZla), 1.0)
        # gap after the affine step, Mehrotra's centring
        ga = 0.0
        for i in range(3):
            l0, l1, l2 = lam[i]
            s0, s1, s2 = dSa[i]
            t0, t1, t2 = dZa[i]
            ga = ga + ((l0 + aa * s0) * (l0 + aa * t0) + (l1 + aa * s1) * (l1 + aa * t1)
                       + (l2 + aa * s2) * (l2 + aa * t2))
        for r_ in range(nl):
            ga = ga + (laml[r_] + aa * dSla[r_]) * (laml[r_] + aa * dZla[r_])
        sig = ga / gap
        sig = sig * sig * sig
        smu = sig * mu
        # corrector: lam o (dz~ + ds~) = smu e - lam o lam - dsa o dza
        qc = []
        for i in range(3):
            l0, l1, l2 = lam[i]
            s0, s1, s2 = dSa[i]
            t0, t1, t2 = dZa[i]
            r0 = smu - (l0 * l0 + l1 * l1 + l2 * l2) - (s0 * t0 + s1 * t1 + s2 * t2)
            r1 = -2.0 * l0 * l1 - (s0 * t1 + t0 * s1)
            r2 = -2.0 * l0 * l2 - (s0 * t2 + t0 * s2)
            # solve lam o q = r
            q0 = (l0 * r0 - l1 * r1 - l2 * r2) / (l0 * l0 - l1 * l1 - l2 * l2)
            il0 = 1.0 / l0
            qc.append((q0, (r1 - q0 * l1) * il0, (r2 - q0 * l2) * il0))
        qlc = [(smu - laml[r_] * laml[r_] - dSla[r_] * dZla[r_]) / laml[r_]
               for r_ in range(nl)]
        dN, dS, dZ, dSl, dZl = direction(qc, qlc)
        al = min(0.99 * steplen(dS, dZ, dSl, dZl), 1.0)
        n = [n[0] + al * dN[0], n[1] + al * dN[1], n[2] + al * dN[2]]
        # back from the scaled space: s = W (lam + al ds~), z = W^-1 (lam + al dz~)
        for i in range(3):
            w0, w1, w2, eta, ie, c1 = W[i]
            l0, l1, l2 = lam[i]
            v0, v1, v2 = l0 + al * dS[i][0], l1 + al * dS[i][1], l2 + al * dS[i][2]
            a_ = w1 * v1 + w2 * v2
            t_ = a_ * c1 + v0
            s[3 * i] = (w0 * v0 + a_) * eta
            s[3 * i + 1] = (v1 + w1 * t_) * eta
            s[3 * i + 2] = (v2 + w2 * t_) * eta
            v0, v1, v2 = l0 + al * dZ[i][0], l1 + al * dZ[i][1], l2 + al * dZ[i][2]
            a_ = w1 * v1 + w2 * v2
            t_ = a_ * c1 - v0
            z[3 * i] = (w0 * v0 - a_) * ie
            z[3 * i + 1] = (v1 + w1 * t_) * ie
            z[3 * i + 2] = (v2 + w2 * t_) * ie
        for r_ in range(nl):
            sl[r_] = wl[r_] * (laml[r_] + al * dSl[r_])
            zl[r_] = (laml[r_] + al * dZl[r_]) / wl[r_]
    return n, z, s, zl, sl, status, it, err
