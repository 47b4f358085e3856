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

import math

import numpy as np

from .screws import cross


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

    The fastest single-grasp form of this route we could write: numpy is called only
    for the solve and the result.
    """
    P = np.asarray(points, dtype=float).ravel().tolist()
    N = np.asarray(normals, dtype=float).ravel().tolist()
    cols = []
    frames = []
    for i in range(3):
        x, y, z = N[3 * i:3 * i + 3]
        r = 1.0 / math.sqrt(x * x + y * y + z * z)
        x, y, z = x * r, y * r, z * r
        s = 1.0 if z >= 0 else -1.0
        a = -1.0 / (s + z)
        b = x * y * a
        t1 = (1 + s * x * x * a, s * b, -s * x)
        t2 = (b, s + y * y * a, -y)
        px, py, pz = P[3 * i:3 * i + 3]
        for t in (t1, t2):
            cols.append((t[0], t[1], t[2], py * t[2] - pz * t[1], pz * t[0] - px * t[2],
                         px * t[1] - py * t[0]))
        frames.append((t1, t2))
    c = np.linalg.solve(np.array(cols).T, np.asarray(wrench, dtype=float)).tolist()
    out = []
    for i, (t1, t2) in enumerate(frames):
        a, b = c[2 * i], c[2 * i + 1]
        fx, fy, fz = a * t1[0] + b * t2[0], a * t1[1] + b * t2[1], a * t1[2] + b * t2[2]
        px, py, pz = P[3 * i:3 * i + 3]
        out.append((fx, fy, fz, py * fz - pz * fy, pz * fx - px * fz, px * fy - py * fx))
    return np.array(out)
