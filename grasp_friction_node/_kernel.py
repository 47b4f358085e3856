"""
The paper's construction, written once for Python floats and numpy arrays alike.

Every quantity is a component: a ``float`` for one grasp (numpy's per-call overhead would
dominate a three-finger problem) or an array of shape ``(B,)`` for a batch. The code is
straight-line arithmetic (``+ - * /``) so that one code path serves both; it is
unrolled by hand because each Python function call costs as much as ten flops. The
batch forms (:func:`operator_into`, :func:`apply_into`) do the same arithmetic with
``out=`` into preallocated rows, which keeps a chunk in cache.

Projective form: the point ``p`` where the tangent planes meet is kept homogeneous,
``(x; w)`` with ``w = det(n_1, n_2, n_3)``, and the intersection line of two planes is
``S_i = (n_j x n_k; d_k n_j - d_j n_k)``. Parallel planes then give ``S_i`` a zero
direction (the couple ``Omega nu_j``, up to scale), and planes meeting at infinity give
``w = 0``, so ``u_i = x`` for every ``i``: the paper's special cases need no branch.

:func:`basis` builds every screw about the centroid ``c`` of the contacts (for the
screws themselves and the exact singularity margin); :func:`operator` builds only what
eq. (11) needs, about the first contact, with unnormalised normals (scale factors cancel
in eq. 11). See :mod:`grasp_friction_node.screws` for conventions.
"""

import math
import struct

import numpy as np

THIRD = 1.0 / 3.0
SEVEN_THIRDS = 7.0 / 3.0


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


def operator(P, N):
    """
    Build the operator of eq. (11) and the quantities that certify it, with few flops.

    Works about the first contact ``p_1`` (``q_i = p_i - p_1``, so ``q_1 = 0`` and
    ``d_1 = 0``) and uses two identities of the construction: every ``Sigma_i(p_i)`` is
    the contact-plane normal ``nT = q_2 x q_3``, and the six denominators of eq. (10)
    are one number up to sign, ``[xi_i|Sigma_i] = -[eta_i|S_i] = x . nT =: D`` (because
    ``q_i . nT = 0``, and ``S_i(p_i) x n_i = -u_i``). Then
    ``f_i = ([X|Sigma_i] u_i - [X|S_i] e_i) / D``: fingers 2 and 3 are computed so, and
    finger 1 is what remains of ``X``. Scale factors cancel, so the normals need not
    be unit.

    Parameters
    ----------
    P : sequence of 9 components
        Contact points ``p_1, p_2, p_3`` [m], finger-major ``(x1, y1, z1, x2, ...)``.
    N : sequence of 9 components
        Inward normals (any non-zero length), same order.

    Returns
    -------
    op : tuple of 38 components
        The input of :func:`apply`.
    rhs, nT2, Q, N2 : components
        A certificate that the grasp is regular: the margin and the distance checks of
        :class:`~grasp_friction_node.Grasp` pass when ``rhs < 1 / tol^2`` (``rhs``
        bounds ``1 / margin^2`` from above) and ``nT2 > 9 tol^2 Q^2``, with
        ``nT2 = |nT|^2`` and ``Q = |q_2|^2 + |q_3|^2``. ``N2`` is the product of the
        squared normal lengths (far from 1, the products may under/overflow).

    """
    p0x, p0y, p0z, p1x, p1y, p1z, p2x, p2y, p2z = P
    n0x, n0y, n0z, n1x, n1y, n1z, n2x, n2y, n2z = N
    q1x, q1y, q1z = p1x - p0x, p1y - p0y, p1z - p0z
    q2x, q2y, q2z = p2x - p0x, p2y - p0y, p2z - p0z
    tx = q1y * q2z - q1z * q2y
    ty = q1z * q2x - q1x * q2z
    tz = q1x * q2y - q1y * q2x
    # directions of S_2 and S_3 (S_1's is not needed)
    l1x, l1y, l1z = n2y * n0z - n2z * n0y, n2z * n0x - n2x * n0z, n2x * n0y - n2y * n0x
    l2x, l2y, l2z = n0y * n1z - n0z * n1y, n0z * n1x - n0x * n1z, n0x * n1y - n0y * n1x
    w = n1x * l1x + n1y * l1y + n1z * l1z
    d1 = n1x * q1x + n1y * q1y + n1z * q1z
    d2 = n2x * q2x + n2y * q2y + n2z * q2z
    # p = (x; w) about p_1: x = sum d_i l_i with d_1 = 0
    xx = d1 * l1x + d2 * l2x
    xy = d1 * l1y + d2 * l2y
    xz = d1 * l1z + d2 * l2z
    D = xx * tx + xy * ty + xz * tz
    # certificate: with Q = |q_2|^2 + |q_3|^2 >= 3 L^2, |u_i|^2 <= 2 (|x|^2 + w^2 Q)
    # and |e_i|^2 (L^2 |l_i|^2 + |mS_i|^2) <= 7 L^2 nT2 prod |n_j|^2 (moments about
    # the centroid); nT2 <= |sigma_i|^2 |sigma_j|^2 bounds the coincidence checks
    Q = q1x * q1x + q1y * q1y + q1z * q1z + q2x * q2x + q2y * q2y + q2z * q2z
    nT2 = tx * tx + ty * ty + tz * tz
    N2 = ((n0x * n0x + n0y * n0y + n0z * n0z) * (n1x * n1x + n1y * n1y + n1z * n1z)
          * (n2x * n2x + n2y * n2y + n2z * n2z))
    r = 1.0 / D
    rhs = (nT2 * (2.0 * (xx * xx + xy * xy + xz * xz + w * w * Q) + SEVEN_THIRDS * Q * N2)
           * (r * r))
    # u_i = x - w q_i along p p_i and e_i = n_i x nT along eta_i, both over D
    xx, xy, xz, w, tx, ty, tz = xx * r, xy * r, xz * r, w * r, tx * r, ty * r, tz * r
    op = (p0x, p0y, p0z, p1x, p1y, p1z, p2x, p2y, p2z, n0x, n0y, n0z,
          q1x, q1y, q1z, q2x, q2y, q2z, l1x, l1y, l1z, l2x, l2y, l2z, d1, d2,
          w * q1x - xx, w * q1y - xy, w * q1z - xz,
          n1z * ty - n1y * tz, n1x * tz - n1z * tx, n1y * tx - n1x * ty,
          xx - w * q2x, xy - w * q2y, xz - w * q2z,
          n2z * ty - n2y * tz, n2x * tz - n2z * tx, n2y * tx - n2x * ty)
    return op, rhs, nT2, Q, N2


def apply(op, W):
    """
    Friction parts ``P_i(X)`` of a wrench ``X`` (eq. 11): their forces and moments.

    Parameters
    ----------
    op : tuple
        From :func:`operator`.
    W : sequence of 6 components
        The wrench ``(f; m)``, moment about the frame origin.

    Returns
    -------
    tuple of 18 components, finger-major ``(f_1, m_1, f_2, ...)``, moments about the
    frame origin.

    """
    (p0x, p0y, p0z, p1x, p1y, p1z, p2x, p2y, p2z, n0x, n0y, n0z,
     q1x, q1y, q1z, q2x, q2y, q2z, l1x, l1y, l1z, l2x, l2y, l2z, d1, d2,
     U1x, U1y, U1z, E1x, E1y, E1z, U2x, U2y, U2z, E2x, E2y, E2z) = op
    fx, fy, fz, mx, my, mz = W
    # moment about p_1: X(p_1) = m + f x p_1
    ax = mx + fy * p0z - fz * p0y
    ay = my + fz * p0x - fx * p0z
    az = mz + fx * p0y - fy * p0x
    fn = fx * n0x + fy * n0y + fz * n0z
    # [X|Sigma_i] (Sigma_2 through p_1 along -q_3, Sigma_3 along q_2) and [X|S_i]
    # (S_i has moment -d_3 n_1, resp. d_2 n_1, about p_1)
    x1 = q2x * ax + q2y * ay + q2z * az
    x2 = q1x * ax + q1y * ay + q1z * az
    y1 = l1x * ax + l1y * ay + l1z * az - d2 * fn
    y2 = l2x * ax + l2y * ay + l2z * az + d1 * fn
    g1x, g1y, g1z = x1 * U1x + y1 * E1x, x1 * U1y + y1 * E1y, x1 * U1z + y1 * E1z
    g2x, g2y, g2z = x2 * U2x + y2 * E2x, x2 * U2y + y2 * E2y, x2 * U2z + y2 * E2z
    h1x, h1y, h1z = p1y * g1z - p1z * g1y, p1z * g1x - p1x * g1z, p1x * g1y - p1y * g1x
    h2x, h2y, h2z = p2y * g2z - p2z * g2y, p2z * g2x - p2x * g2z, p2x * g2y - p2y * g2x
    return (fx - g1x - g2x, fy - g1y - g2y, fz - g1z - g2z,
            mx - h1x - h2x, my - h1y - h2y, mz - h1z - h2z,
            g1x, g1y, g1z, h1x, h1y, h1z, g2x, g2y, g2z, h2x, h2y, h2z)


#: Set by :mod:`grasp_friction_node.decomposition`: what :func:`decompose` falls back on
#: (anything but one plain regular grasp: batches, other input types, errors), and the
#: thresholds of the fast certificate.
general = _KTOL2 = _K9TOL2 = None
_S18 = struct.Struct('18d')
_SHAPE36 = (3, 6)
_empty = np.empty
_isfinite = math.isfinite
_F64 = np.dtype(float)


# The one-shot form of ``Grasp.decompose``, fused. For one grasp given as float arrays
# (the planner's call on a new grasp) the construction and eq. (11) run in one Python
# frame, operator() and apply() fused, with the same certificate (the same answer to
# rounding, ~1e-15 relative); everything else (a batch, other types, a grasp the
# certificate cannot pass, bad input) goes to `general`, which gives the Grasp path's
# answer or raises its errors. It is the public grasp_friction_node.decompose itself
# (decomposition.py gives it its docstring and name).
def decompose(points, normals, wrench):
    """Split a wrench on a new grasp (the public ``decompose``; documented there)."""
    # (operator()'s first lines again: a call passing its ~25 values would cost an eighth
    # of the whole, and this is the path that must beat a 6x6 solve three times over)
    try:
        # a batch, or not float64 (tolist would give exact ints or long doubles): the
        # general path converts
        if points.size != 9 or not (points.dtype is normals.dtype is wrench.dtype is _F64):
            raise ValueError
        (p0x, p0y, p0z), (p1x, p1y, p1z), (p2x, p2y, p2z) = points.tolist()
        (n0x, n0y, n0z), (n1x, n1y, n1z), (n2x, n2y, n2z) = normals.tolist()
        fx, fy, fz, mx, my, mz = wrench.tolist()
        q1x, q1y, q1z = p1x - p0x, p1y - p0y, p1z - p0z
        q2x, q2y, q2z = p2x - p0x, p2y - p0y, p2z - p0z
        tx = q1y * q2z - q1z * q2y
        ty = q1z * q2x - q1x * q2z
        tz = q1x * q2y - q1y * q2x
        l1x, l1y, l1z = n2y * n0z - n2z * n0y, n2z * n0x - n2x * n0z, n2x * n0y - n2y * n0x
        l2x, l2y, l2z = n0y * n1z - n0z * n1y, n0z * n1x - n0x * n1z, n0x * n1y - n0y * n1x
        w = n1x * l1x + n1y * l1y + n1z * l1z
        d1 = n1x * q1x + n1y * q1y + n1z * q1z
        d2 = n2x * q2x + n2y * q2y + n2z * q2z
        xx, xy, xz = d1 * l1x + d2 * l2x, d1 * l1y + d2 * l2y, d1 * l1z + d2 * l2z
        D = xx * tx + xy * ty + xz * tz
        Q = q1x * q1x + q1y * q1y + q1z * q1z + q2x * q2x + q2y * q2y + q2z * q2z
        nT2 = tx * tx + ty * ty + tz * tz
        N2 = ((n0x * n0x + n0y * n0y + n0z * n0z) * (n1x * n1x + n1y * n1y + n1z * n1z)
              * (n2x * n2x + n2y * n2y + n2z * n2z))
        # the certificate of operator(), rhs < 1 / tol^2 with rhs's D^2 moved across (it
        # also makes D non-zero); NaN anywhere fails it
        ok = (_KTOL2 * nT2 * (2.0 * (xx * xx + xy * xy + xz * xz + w * w * Q)
                              + SEVEN_THIRDS * Q * N2) < D * D
              and nT2 > _K9TOL2 * Q * Q and 1e-100 < N2 < 1e100
              and _isfinite(fx + fy + fz + mx + my + mz))
    except Exception:       # noqa: B902 (not one plain grasp of numbers: the general
        ok = False          # path decides, and raises the Grasp path's error)
    if not ok:
        return general(points, normals, wrench)
    # apply() with the operator's rows inline: X(p_1), [X|Sigma_i] and [X|S_i] over D
    ax = mx + fy * p0z - fz * p0y
    ay = my + fz * p0x - fx * p0z
    az = mz + fx * p0y - fy * p0x
    fn = fx * n0x + fy * n0y + fz * n0z
    r = 1.0 / D
    x1 = (q2x * ax + q2y * ay + q2z * az) * r
    x2 = (q1x * ax + q1y * ay + q1z * az) * r
    y1 = (l1x * ax + l1y * ay + l1z * az - d2 * fn) * r
    y2 = (l2x * ax + l2y * ay + l2z * az + d1 * fn) * r
    g1x = x1 * (w * q1x - xx) + y1 * (n1z * ty - n1y * tz)
    g1y = x1 * (w * q1y - xy) + y1 * (n1x * tz - n1z * tx)
    g1z = x1 * (w * q1z - xz) + y1 * (n1y * tx - n1x * ty)
    g2x = x2 * (xx - w * q2x) + y2 * (n2z * ty - n2y * tz)
    g2y = x2 * (xy - w * q2y) + y2 * (n2x * tz - n2z * tx)
    g2z = x2 * (xz - w * q2z) + y2 * (n2y * tx - n2x * ty)
    h1x, h1y, h1z = p1y * g1z - p1z * g1y, p1z * g1x - p1x * g1z, p1x * g1y - p1y * g1x
    h2x, h2y, h2z = p2y * g2z - p2z * g2y, p2z * g2x - p2x * g2z, p2x * g2y - p2y * g2x
    # packed straight into the new array's buffer (np.fromiter costs twice as much)
    out = _empty(_SHAPE36)
    _S18.pack_into(out, 0, fx - g1x - g2x, fy - g1y - g2y, fz - g1z - g2z,
                   mx - h1x - h2x, my - h1y - h2y, mz - h1z - h2z,
                   g1x, g1y, g1z, h1x, h1y, h1z, g2x, g2y, g2z, h2x, h2y, h2z)
    return out


# -- batch forms: the same arithmetic as operator() and apply(), every result written
# into preallocated rows (``out=``), so that a chunk's temporaries stay in cache and no
# memory is allocated per operation.

_mul, _add, _sub = np.multiply, np.add, np.subtract

#: Rows of scratch that :func:`operator_into` needs.
OPERATOR_ROWS = 42
#: Rows of scratch that :func:`apply_into` needs.
APPLY_ROWS = 9


def _cross(a, b, out, t):
    """``out = a x b`` (3-tuples of rows); ``t`` is a scratch row."""
    ax, ay, az = a
    bx, by, bz = b
    ox, oy, oz = out
    _mul(ay, bz, ox)
    _mul(az, by, t)
    _sub(ox, t, ox)
    _mul(az, bx, oy)
    _mul(ax, bz, t)
    _sub(oy, t, oy)
    _mul(ax, by, oz)
    _mul(ay, bx, t)
    _sub(oz, t, oz)


def _dot(a, b, out, t):
    """``out = a . b`` (3-tuples of rows); ``t`` is a scratch row."""
    _mul(a[0], b[0], out)
    _mul(a[1], b[1], t)
    _add(out, t, out)
    _mul(a[2], b[2], t)
    _add(out, t, out)


def operator_into(P, N, S, certify=True):
    """
    Batch form of :func:`operator`, written into the rows of ``S``.

    Parameters
    ----------
    P, N : ndarray, shape (9, m)
        Points and normals as components.
    S : ndarray, shape (OPERATOR_ROWS, m)
        Scratch; the returned rows are views of it (and of ``P``, ``N``).
    certify : bool
        Compute the certificate (else ``rhs, nT2, Q, N2`` are None).

    Returns
    -------
    The same as :func:`operator`.

    """
    p0, p1, p2 = tuple(P[0:3]), tuple(P[3:6]), tuple(P[6:9])
    n0, n1, n2 = tuple(N[0:3]), tuple(N[3:6]), tuple(N[6:9])
    rows = tuple(S)
    q1, q2, l1, l2 = rows[0:3], rows[3:6], rows[6:9], rows[9:12]
    d1, d2 = rows[12], rows[13]
    U1, E1, U2, E2 = rows[14:17], rows[17:20], rows[20:23], rows[23:26]
    t, x = rows[26:29], rows[29:32]
    w, D, Q, nT2, N2, rhs, a, b = rows[32:40]
    for o, u, v in zip(q1 + q2, p1 + p2, p0 + p0):
        _sub(u, v, o)
    _cross(q1, q2, t, a)
    _cross(n2, n0, l1, a)
    _cross(n0, n1, l2, a)
    _dot(n1, l1, w, a)
    _dot(n1, q1, d1, a)
    _dot(n2, q2, d2, a)
    for o, u, v in zip(x, l1, l2):
        _mul(d1, u, o)
        _mul(d2, v, a)
        _add(o, a, o)
    _dot(x, t, D, a)
    r = D
    if certify:
        # rhs = nT2 (2 (|x|^2 + w^2 Q) + 7/3 Q N2) / D^2
        _dot(q1, q1, Q, a)
        _dot(q2, q2, b, a)
        _add(Q, b, Q)
        _dot(t, t, nT2, a)
        _dot(n0, n0, N2, a)
        _dot(n1, n1, b, a)
        _mul(N2, b, N2)
        _dot(n2, n2, b, a)
        _mul(N2, b, N2)
        _dot(x, x, rhs, a)
        _mul(w, w, b)
        _mul(b, Q, b)
        _add(rhs, b, rhs)
        _mul(rhs, 2.0, rhs)
        _mul(Q, N2, b)
        _mul(b, SEVEN_THIRDS, b)
        _add(rhs, b, rhs)
        _mul(rhs, nT2, rhs)
        np.divide(1.0, D, out=r)
        _mul(r, r, b)
        _mul(rhs, b, rhs)
    else:
        np.divide(1.0, D, out=r)
        rhs = nT2 = Q = N2 = None
    for v in x + t + (w,):
        _mul(v, r, v)
    for o, qa, qb, xc in zip(zip(U1, U2), q1, q2, x):
        _mul(w, qa, o[0])
        _sub(o[0], xc, o[0])
        _mul(w, qb, o[1])
        _sub(xc, o[1], o[1])
    _cross(t, n1, E1, a)
    _cross(t, n2, E2, a)
    op = p0 + p1 + p2 + n0 + q1 + q2 + l1 + l2 + (d1, d2) + U1 + E1 + U2 + E2
    return op, rhs, nT2, Q, N2


def apply_into(op, W, out, T):
    """
    Batch form of :func:`apply`, written into ``out``.

    Parameters
    ----------
    op : tuple
        From :func:`operator_into` (or :func:`operator`).
    W : ndarray, shape (6, m)
        The wrench as components.
    out : ndarray, shape (18, m)
        Receives the 18 components of :func:`apply`.
    T : ndarray, shape (APPLY_ROWS, m)
        Scratch.

    """
    (p0x, p0y, p0z, p1x, p1y, p1z, p2x, p2y, p2z, n0x, n0y, n0z,
     q1x, q1y, q1z, q2x, q2y, q2z, l1x, l1y, l1z, l2x, l2y, l2z, d1, d2,
     U1x, U1y, U1z, E1x, E1y, E1z, U2x, U2y, U2z, E2x, E2y, E2z) = op
    fx, fy, fz, mx, my, mz = W
    f = (fx, fy, fz)
    a = ax, ay, az = T[0], T[1], T[2]
    fn, x1, x2, y1, y2, t = T[3], T[4], T[5], T[6], T[7], T[8]
    _cross(f, (p0x, p0y, p0z), a, t)
    _add(ax, mx, ax)
    _add(ay, my, ay)
    _add(az, mz, az)
    _dot(f, (n0x, n0y, n0z), fn, t)
    _dot((q2x, q2y, q2z), a, x1, t)
    _dot((q1x, q1y, q1z), a, x2, t)
    _dot((l1x, l1y, l1z), a, y1, t)
    _mul(d2, fn, t)
    _sub(y1, t, y1)
    _dot((l2x, l2y, l2z), a, y2, t)
    _mul(d1, fn, t)
    _add(y2, t, y2)
    g1, h1, g2, h2 = out[6:9], out[9:12], out[12:15], out[15:18]
    for g, U, E in zip(g1, (U1x, U1y, U1z), (E1x, E1y, E1z)):
        _mul(x1, U, g)
        _mul(y1, E, t)
        _add(g, t, g)
    for g, U, E in zip(g2, (U2x, U2y, U2z), (E2x, E2y, E2z)):
        _mul(x2, U, g)
        _mul(y2, E, t)
        _add(g, t, g)
    _cross((p1x, p1y, p1z), g1, h1, t)
    _cross((p2x, p2y, p2z), g2, h2, t)
    for k, (v, b, c) in enumerate(zip(W, tuple(g1) + tuple(h1), tuple(g2) + tuple(h2))):
        _sub(v, b, out[k])
        _sub(out[k], c, out[k])
