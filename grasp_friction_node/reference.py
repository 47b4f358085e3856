"""
Independent formulation: the Holzmann–McCarthy route, one 6x6 solve per grasp.

Used as a test oracle and as the benchmark peer of :class:`~grasp_friction_node.Grasp`.
Each friction wrench is a tangential force ``f_i = a_i t1_i + b_i t2_i`` through ``p_i``;
the six unknowns solve ``G c = X`` with the columns of ``G`` the tangent-force lines
``(t; p_i x t)``. Nothing of the paper's construction is shared.

References
----------
W. Holzmann and J. M. McCarthy, "Computing the Friction Forces Associated with a
Three-Fingered Grasp", IEEE J. Robotics and Automation RA-1(4), 1985.

"""

import numpy as np

from .screws import cross

_F = np.dtype(float)


def tangent_basis(normals):
    """
    Orthonormal ``(t1, t2)`` with ``t1 x t2 = n`` for unit normals, shape ``(..., 2, 3)``.

    Branch-free in the sign of ``n_z`` (Duff et al., "Building an orthonormal basis,
    revisited", JCGT 2017).
    """
    n = np.asarray(normals, dtype=float)
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    s = np.where(z >= 0, 1.0, -1.0)
    a = -1.0 / (s + z)
    b = x * y * a
    t1 = np.stack([1 + s * x * x * a, s * b, -s * x], axis=-1)
    t2 = np.stack([b, s + y * y * a, -y], axis=-1)
    return np.stack([t1, t2], axis=-2)


def tangent_force_matrix(points, normals):
    """
    Build the 6x6 matrix ``G`` of tangent-force screws, shape ``(..., 6, 6)``.

    Column ``2 i + a`` is the line through ``p_i`` along ``t_a`` of finger ``i``.
    """
    p = np.asarray(points, dtype=float)
    n = np.asarray(normals, dtype=float)
    n = n / np.sqrt((n * n).sum(axis=-1, keepdims=True))
    T = tangent_basis(n)                                   # (..., 3, 2, 3)
    t = T.reshape(T.shape[:-3] + (6, 3))
    q = np.repeat(p, 2, axis=-2)                           # the point of each column
    G = np.swapaxes(np.concatenate([t, cross(q, t)], axis=-1), -1, -2)
    return G, T


def decompose(points, normals, wrench):
    """
    Split ``wrench`` into three tangential contact wrenches, by one 6x6 solve.

    Parameters
    ----------
    points : array-like, shape (..., 3, 3)
        Contact points [m].
    normals : array-like, shape (..., 3, 3)
        Inward normals, any non-zero length.
    wrench : array-like, shape (..., 6)
        ``(f; m)``, moment about the frame origin.

    Returns
    -------
    parts : ndarray, shape (..., 3, 6)
        The same quantity as :meth:`grasp_friction_node.Grasp.decompose`.

    """
    p = np.asarray(points, dtype=float)
    G, T = tangent_force_matrix(p, normals)
    w = np.asarray(wrench, dtype=float)
    coef = np.linalg.solve(G, w[..., None])[..., 0].reshape(p.shape[:-2] + (3, 2, 1))
    f = (coef * T).sum(axis=-2)
    return np.concatenate([f, cross(p, f)], axis=-1)


def decompose_one(points, normals, wrench):
    """
    :func:`decompose` for one grasp, with the matrix assembled in Python floats.

    The fastest single-grasp form of this route we could write (straight-line code,
    as in :mod:`grasp_friction_node._kernel`): numpy is called only to convert the
    inputs, for the solve and for the result.
    """
    p0x, p0y, p0z, p1x, p1y, p1z, p2x, p2y, p2z = np.asarray(points, _F).ravel().tolist()
    n0x, n0y, n0z, n1x, n1y, n1z, n2x, n2y, n2z = np.asarray(normals, _F).ravel().tolist()
    r = (n0x * n0x + n0y * n0y + n0z * n0z) ** -0.5
    x, y, z = n0x * r, n0y * r, n0z * r
    s = 1.0 if z >= 0 else -1.0
    a = -1.0 / (s + z)
    b = x * y * a
    a0x, a0y, a0z = 1.0 + s * x * x * a, s * b, -s * x
    b0x, b0y, b0z = b, s + y * y * a, -y
    r = (n1x * n1x + n1y * n1y + n1z * n1z) ** -0.5
    x, y, z = n1x * r, n1y * r, n1z * r
    s = 1.0 if z >= 0 else -1.0
    a = -1.0 / (s + z)
    b = x * y * a
    a1x, a1y, a1z = 1.0 + s * x * x * a, s * b, -s * x
    b1x, b1y, b1z = b, s + y * y * a, -y
    r = (n2x * n2x + n2y * n2y + n2z * n2z) ** -0.5
    x, y, z = n2x * r, n2y * r, n2z * r
    s = 1.0 if z >= 0 else -1.0
    a = -1.0 / (s + z)
    b = x * y * a
    a2x, a2y, a2z = 1.0 + s * x * x * a, s * b, -s * x
    b2x, b2y, b2z = b, s + y * y * a, -y
    # moments p_i x t of the tangent-force lines
    ma0 = p0y * a0z - p0z * a0y, p0z * a0x - p0x * a0z, p0x * a0y - p0y * a0x
    mb0 = p0y * b0z - p0z * b0y, p0z * b0x - p0x * b0z, p0x * b0y - p0y * b0x
    ma1 = p1y * a1z - p1z * a1y, p1z * a1x - p1x * a1z, p1x * a1y - p1y * a1x
    mb1 = p1y * b1z - p1z * b1y, p1z * b1x - p1x * b1z, p1x * b1y - p1y * b1x
    ma2 = p2y * a2z - p2z * a2y, p2z * a2x - p2x * a2z, p2x * a2y - p2y * a2x
    mb2 = p2y * b2z - p2z * b2y, p2z * b2x - p2x * b2z, p2x * b2y - p2y * b2x
    # row-major 6x6: column 2 i + a is the line through p_i along t_a of finger i
    G = np.array((a0x, b0x, a1x, b1x, a2x, b2x,
                  a0y, b0y, a1y, b1y, a2y, b2y,
                  a0z, b0z, a1z, b1z, a2z, b2z,
                  ma0[0], mb0[0], ma1[0], mb1[0], ma2[0], mb2[0],
                  ma0[1], mb0[1], ma1[1], mb1[1], ma2[1], mb2[1],
                  ma0[2], mb0[2], ma1[2], mb1[2], ma2[2], mb2[2])).reshape(6, 6)
    c0, d0, c1, d1, c2, d2 = np.linalg.solve(G, np.asarray(wrench, _F)).tolist()
    f0x, f0y, f0z = c0 * a0x + d0 * b0x, c0 * a0y + d0 * b0y, c0 * a0z + d0 * b0z
    f1x, f1y, f1z = c1 * a1x + d1 * b1x, c1 * a1y + d1 * b1y, c1 * a1z + d1 * b1z
    f2x, f2y, f2z = c2 * a2x + d2 * b2x, c2 * a2y + d2 * b2y, c2 * a2z + d2 * b2z
    return np.fromiter((f0x, f0y, f0z, p0y * f0z - p0z * f0y, p0z * f0x - p0x * f0z,
                        p0x * f0y - p0y * f0x,
                        f1x, f1y, f1z, p1y * f1z - p1z * f1y, p1z * f1x - p1x * f1z,
                        p1x * f1y - p1y * f1x,
                        f2x, f2y, f2z, p2y * f2z - p2z * f2y, p2z * f2x - p2x * f2z,
                        p2x * f2y - p2y * f2x), _F).reshape(3, 6)
