"""
The paper's construction, written once for Python floats and numpy arrays alike.

Every quantity is a component: a ``float`` for one grasp (numpy's per-call overhead would
dominate a three-finger problem) or an array of shape ``(B,)`` for a batch. The code is
straight-line arithmetic (``+ - * /``) so that one code path serves both; it is
unrolled by hand because each Python function call costs as much as ten flops.

Projective form: the point ``p`` where the tangent planes meet is kept homogeneous,
``(x; w)`` with ``w = det(n_1, n_2, n_3)``, and the intersection line of two planes is
``S_i = (n_j x n_k; d_k n_j - d_j n_k)``. Parallel planes then give ``S_i`` a zero
direction (the couple ``Omega nu_j``, up to scale), and planes meeting at infinity give
``w = 0``, so ``u_i = x`` for every ``i``: the paper's special cases need no branch. Scale
factors cancel in eq. (11), so nothing is normalised except the normals.

Everything is computed about the centroid ``c`` of the contacts (better conditioned, and
invariant under rigid motions); see :mod:`grasp_friction_node.screws` for conventions.
"""

THIRD = 1.0 / 3.0


def basis(P, N):
    """
    Centred screws of Theorem 1, for one grasp or a batch.

    Parameters
    ----------
    P : sequence of 9 components
        Contact points ``p_1, p_2, p_3`` [m], finger-major ``(x1, y1, z1, x2, ...)``.
    N : sequence of 9 components
        Unit inward normals, same order.

    Returns
    -------
    tuple
        ``(c, q, L2, sigma, nT, l, mS, x, w, u, e, den_xi, den_eta)``, every vector a
        3-tuple of components and every per-finger item a 3-tuple of those:
        centroid ``c``; points about it ``q``; squared RMS contact radius ``L2`` [m^2];
        ``sigma_i = q_k - q_j`` (direction of ``Sigma_i``); contact-plane normal
        ``nT = sigma_j x sigma_k``; direction ``l_i`` and moment about ``c`` ``mS_i``
        of ``S_i``; homogeneous ``p = (x; w)`` about ``c``; directions ``u_i`` of
        ``xi_i`` and ``e_i`` of ``eta_i``; ``den_xi = [xi_i|Sigma_i]`` and
        ``den_eta = [eta_i|S_i]``.

    """
    p0x, p0y, p0z, p1x, p1y, p1z, p2x, p2y, p2z = P
    n0x, n0y, n0z, n1x, n1y, n1z, n2x, n2y, n2z = N
    cx = (p0x + p1x + p2x) * THIRD
    cy = (p0y + p1y + p2y) * THIRD
    cz = (p0z + p1z + p2z) * THIRD
    q0x, q0y, q0z = p0x - cx, p0y - cy, p0z - cz
    q1x, q1y, q1z = p1x - cx, p1y - cy, p1z - cz
    q2x, q2y, q2z = p2x - cx, p2y - cy, p2z - cz
    L2 = (q0x * q0x + q0y * q0y + q0z * q0z + q1x * q1x + q1y * q1y + q1z * q1z
          + q2x * q2x + q2y * q2y + q2z * q2z) * THIRD
    # Sigma_i is the line p_j p_k, (i, j, k) circular.
    s0x, s0y, s0z = q2x - q1x, q2y - q1y, q2z - q1z
    s1x, s1y, s1z = q0x - q2x, q0y - q2y, q0z - q2z
    s2x, s2y, s2z = q1x - q0x, q1y - q0y, q1z - q0z
    tx = s0y * s1z - s0z * s1y
    ty = s0z * s1x - s0x * s1z
    tz = s0x * s1y - s0y * s1x
    # Tangent planes Pi_i: n_i . r = d_i.
    d0 = n0x * q0x + n0y * q0y + n0z * q0z
    d1 = n1x * q1x + n1y * q1y + n1z * q1z
    d2 = n2x * q2x + n2y * q2y + n2z * q2z
    # S_i = Pi_j cap Pi_k = (n_j x n_k; d_k n_j - d_j n_k).
    l0x, l0y, l0z = n1y * n2z - n1z * n2y, n1z * n2x - n1x * n2z, n1x * n2y - n1y * n2x
    l1x, l1y, l1z = n2y * n0z - n2z * n0y, n2z * n0x - n2x * n0z, n2x * n0y - n2y * n0x
    l2x, l2y, l2z = n0y * n1z - n0z * n1y, n0z * n1x - n0x * n1z, n0x * n1y - n0y * n1x
    m0x, m0y, m0z = d2 * n1x - d1 * n2x, d2 * n1y - d1 * n2y, d2 * n1z - d1 * n2z
    m1x, m1y, m1z = d0 * n2x - d2 * n0x, d0 * n2y - d2 * n0y, d0 * n2z - d2 * n0z
    m2x, m2y, m2z = d1 * n0x - d0 * n1x, d1 * n0y - d0 * n1y, d1 * n0z - d0 * n1z
    # p = (x; w), the null vector of the 3x4 system n_i . r - d_i w = 0.
    w = n0x * l0x + n0y * l0y + n0z * l0z
    xx = d0 * l0x + d1 * l1x + d2 * l2x
    xy = d0 * l0y + d1 * l1y + d2 * l2y
    xz = d0 * l0z + d1 * l1z + d2 * l2z
    # u_i along the line p p_i (xi_i in Z_i with omega = u_i).
    u0x, u0y, u0z = xx - w * q0x, xy - w * q0y, xz - w * q0z
    u1x, u1y, u1z = xx - w * q1x, xy - w * q1y, xz - w * q1z
    u2x, u2y, u2z = xx - w * q2x, xy - w * q2y, xz - w * q2z
    # eq. (8): eta_i = [Omega nu_i|Sigma_k] Sigma_j - [Omega nu_i|Sigma_j] Sigma_k has the
    # direction n_i x (sigma_j x sigma_k) = n_i x nT and passes through p_i.
    e0x, e0y, e0z = n0y * tz - n0z * ty, n0z * tx - n0x * tz, n0x * ty - n0y * tx
    e1x, e1y, e1z = n1y * tz - n1z * ty, n1z * tx - n1x * tz, n1x * ty - n1y * tx
    e2x, e2y, e2z = n2y * tz - n2z * ty, n2z * tx - n2x * tz, n2x * ty - n2y * tx
    # [xi_i|Sigma_i] = sigma_i . xi_i(p_j) = u_i . (sigma_k x sigma_i) = u_i . nT.
    c0 = u0x * tx + u0y * ty + u0z * tz
    c1 = u1x * tx + u1y * ty + u1z * tz
    c2 = u2x * tx + u2y * ty + u2z * tz
    # [eta_i|S_i] = e_i . S_i(p_i) with S_i(p_i) = mS_i + l_i x q_i (eta_i(p_i) = 0).
    g0 = (e0x * (m0x + l0y * q0z - l0z * q0y) + e0y * (m0y + l0z * q0x - l0x * q0z)
          + e0z * (m0z + l0x * q0y - l0y * q0x))
    g1 = (e1x * (m1x + l1y * q1z - l1z * q1y) + e1y * (m1y + l1z * q1x - l1x * q1z)
          + e1z * (m1z + l1x * q1y - l1y * q1x))
    g2 = (e2x * (m2x + l2y * q2z - l2z * q2y) + e2y * (m2y + l2z * q2x - l2x * q2z)
          + e2z * (m2z + l2x * q2y - l2y * q2x))
    return ((cx, cy, cz),
            ((q0x, q0y, q0z), (q1x, q1y, q1z), (q2x, q2y, q2z)),
            L2,
            ((s0x, s0y, s0z), (s1x, s1y, s1z), (s2x, s2y, s2z)),
            (tx, ty, tz),
            ((l0x, l0y, l0z), (l1x, l1y, l1z), (l2x, l2y, l2z)),
            ((m0x, m0y, m0z), (m1x, m1y, m1z), (m2x, m2y, m2z)),
            (xx, xy, xz), w,
            ((u0x, u0y, u0z), (u1x, u1y, u1z), (u2x, u2y, u2z)),
            ((e0x, e0y, e0z), (e1x, e1y, e1z), (e2x, e2y, e2z)),
            (c0, c1, c2), (g0, g1, g2))


def _norm2(v):
    return v[0] * v[0] + v[1] * v[1] + v[2] * v[2]


def margin_terms(b):
    """
    Squared numerators and denominators of the six normalised denominators.

    The singularity margin is the smallest of ``|[xi_i|Sigma_i]| / (|u_i| |nT|)`` (the
    sine of the angle between the line ``p p_i`` and the contact plane) and
    ``|[eta_i|S_i]| / (|e_i| sqrt(L^2 |l_i|^2 + |mS_i|^2))`` (the reciprocal product of
    the unit screws ``eta_i`` and ``S_i`` with lengths in units of the contact radius
    ``L``, moments about the centroid; this stays finite when ``S_i`` is a couple).
    Both vanish exactly when Theorem 1's condition fails. They are returned squared,
    as ``(num2, den2)`` pairs, so callers compare without dividing by zero.
    """
    _, _, L2, _, nT, l, mS, _, _, u, e, den_xi, den_eta = b
    nT2 = _norm2(nT)
    terms = [(den_xi[i] * den_xi[i], _norm2(u[i]) * nT2) for i in range(3)]
    terms += [(den_eta[i] * den_eta[i], _norm2(e[i]) * (L2 * _norm2(l[i]) + _norm2(mS[i])))
              for i in range(3)]
    return terms


def operator(b):
    """
    Build the dual rows that apply eq. (11).

    Returns
    -------
    rows : tuple of 6 rows of 6 components
        ``swap(Sigma_i) / [xi_i|Sigma_i]`` for the three fingers, then
        ``swap(S_i) / [eta_i|S_i]``: ``x_i = rows[i] . X_c``, ``y_i = rows[3 + i] . X_c``
        (eq. 10) for a wrench ``X_c`` whose moment is taken about the centroid.

    """
    (q0, q1, q2), sigma, l, mS = b[1], b[3], b[5], b[6]
    den_xi, den_eta = b[11], b[12]
    rows = []
    for (qj, qk), s, den in zip(((q1, q2), (q2, q0), (q0, q1)), sigma, den_xi):
        r = 1.0 / den
        # moment of Sigma_i (direction q_k - q_j through q_j) is q_j x q_k
        rows.append(((qj[1] * qk[2] - qj[2] * qk[1]) * r, (qj[2] * qk[0] - qj[0] * qk[2]) * r,
                     (qj[0] * qk[1] - qj[1] * qk[0]) * r, s[0] * r, s[1] * r, s[2] * r))
    for li, mi, den in zip(l, mS, den_eta):
        r = 1.0 / den
        rows.append((mi[0] * r, mi[1] * r, mi[2] * r, li[0] * r, li[1] * r, li[2] * r))
    return tuple(rows)


def apply(c, rows, u, e, P, W):
    """
    Friction parts ``P_i(X)`` of a wrench ``X`` (eq. 11): their forces and moments.

    Parameters
    ----------
    c : vector
        Centroid the rows refer to.
    rows, u, e
        From :func:`operator` and :func:`basis`.
    P : sequence of 9 components
        Contact points (moments of the parts are taken about the frame origin).
    W : sequence of 6 components
        The wrench ``(f; m)``, moment about the frame origin.

    Returns
    -------
    list of 18 components, finger-major ``(f_1, m_1, f_2, ...)``.

    """
    fx, fy, fz, mx, my, mz = W
    cx, cy, cz = c
    # moment about the centroid: m_c = m + f x c
    mx, my, mz = mx + fy * cz - fz * cy, my + fz * cx - fx * cz, mz + fx * cy - fy * cx
    out = []
    for i in range(3):
        a = rows[i]
        b = rows[3 + i]
        x = a[0] * fx + a[1] * fy + a[2] * fz + a[3] * mx + a[4] * my + a[5] * mz
        y = b[0] * fx + b[1] * fy + b[2] * fz + b[3] * mx + b[4] * my + b[5] * mz
        ui, ei = u[i], e[i]
        gx = x * ui[0] + y * ei[0]
        gy = x * ui[1] + y * ei[1]
        gz = x * ui[2] + y * ei[2]
        px, py, pz = P[3 * i], P[3 * i + 1], P[3 * i + 2]
        out += (gx, gy, gz, py * gz - pz * gy, pz * gx - px * gz, px * gy - py * gx)
    return out
