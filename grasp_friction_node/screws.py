"""
Screws, wrenches and lines: the conventions every module follows.

Conventions
-----------
- A **wrench** (or any screw) is an array of shape ``(..., 6)`` holding ``(f; m)``: the
  force (resultant) ``f``, then the moment ``m`` **about the origin of the frame the
  contact points are given in**. Units N and N·m (lengths in m).
- The helicoidal field of a screw (the paper's Definition 3) is its moment about a
  point ``q``: ``X(q) = m + f x q``.
- A **line** through ``q`` with direction ``d`` is the zero-pitch screw ``(d; q x d)``.
  A couple ``(0; d)`` is a line at infinity (``Omega`` of a line, Definition 6).
- The **reciprocal product** (Definition 5) is ``[X|Y] = f_X . m_Y + f_Y . m_X``; it is
  the same about every point. ``swap(Y) = (m_Y; f_Y)`` turns it into a dot product:
  ``[X|Y] = X . swap(Y)``.
- ``Omega X = (0; f_X)``, so ``[X | Omega Y] = f_X . f_Y``.
- Contact normals point **into** the object; ``nu_i = (n_i; p_i x n_i)`` with ``|n_i| = 1``
  is the normal line at contact ``p_i`` (eq. 1: ``[nu_i | Omega nu_i] = 1``).
- Finger ``i`` is row ``i`` of every ``(..., 3, k)`` array. Frames follow REP 103.

References
----------
D. P. Chevallier and S. Payandeh, "On Computing the Friction Forces Associated with
Three-Fingered Grasp" (the paper), Appendix.

"""

import numpy as np

#: Slice of the force part ``f`` of a ``(..., 6)`` screw.
FORCE = slice(0, 3)
#: Slice of the moment part ``m`` (about the frame origin) of a ``(..., 6)`` screw.
MOMENT = slice(3, 6)


def cross(a, b):
    """
    Cross product over the last axis, shape ``(..., 3)``.

    Written out because :func:`numpy.cross` costs ~10 µs per call on small arrays.
    """
    a = np.asarray(a)
    b = np.asarray(b)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def line(point, direction):
    """
    Zero-pitch screw ``(d; q x d)`` of the line through ``point`` along ``direction``.

    Parameters
    ----------
    point : array-like, shape (..., 3)
        A point ``q`` of the line [m].
    direction : array-like, shape (..., 3)
        Its direction ``d`` (not normalised).

    Returns
    -------
    screw : ndarray, shape (..., 6)

    """
    direction = np.asarray(direction, dtype=float)
    moment = cross(point, direction)
    return np.concatenate(np.broadcast_arrays(direction, moment), axis=-1)


def moment_about(screw, point):
    """
    Helicoidal field ``X(q) = m + f x q``: the moment of ``screw`` about ``point``.

    Parameters
    ----------
    screw : array-like, shape (..., 6)
        The screw ``(f; m)``.
    point : array-like, shape (..., 3)
        The point ``q`` [m].

    Returns
    -------
    moment : ndarray, shape (..., 3)

    """
    screw = np.asarray(screw, dtype=float)
    return screw[..., MOMENT] + cross(screw[..., FORCE], point)


def reciprocal(x, y):
    """
    Reciprocal product ``[X|Y] = f_X . m_Y + f_Y . m_X`` (Definition 5).

    Parameters
    ----------
    x, y : array-like, shape (..., 6)
        Two screws.

    Returns
    -------
    product : ndarray, shape (...)

    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    return (np.einsum('...i,...i->...', x[..., FORCE], y[..., MOMENT])
            + np.einsum('...i,...i->...', y[..., FORCE], x[..., MOMENT]))


def omega(screw):
    """
    Apply ``Omega X = (0; f_X)`` (Definition 6).

    Parameters
    ----------
    screw : array-like, shape (..., 6)
        The screw ``X``.

    Returns
    -------
    couple : ndarray, shape (..., 6)

    """
    screw = np.asarray(screw, dtype=float)
    out = np.zeros_like(screw)
    out[..., MOMENT] = screw[..., FORCE]
    return out


def swap(screw):
    """Exchange force and moment: ``[X|Y]`` is the dot product of ``X`` and the result."""
    screw = np.asarray(screw, dtype=float)
    return np.concatenate([screw[..., MOMENT], screw[..., FORCE]], axis=-1)
