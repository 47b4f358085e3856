"""Hypothesis strategies and helpers: random grasps of every kind (shared by tests)."""

from grasp_friction_node import Grasp, GraspError
from hypothesis import strategies as st
import numpy as np

# a well-conditioned grasp has a margin at least this large
WELL_CONDITIONED = 1e-2


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def rotation(rng):
    """Draw a random rotation matrix (QR of a Gaussian matrix, sign-fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def generic(rng, scale=1.0):
    """Contacts on a sphere-ish object with normals tilted from the inward radial."""
    p = unit(rng.normal(size=(3, 3))) * scale * rng.uniform(0.5, 1.5, size=(3, 1))
    n = unit(-unit(p) + 0.6 * rng.normal(size=(3, 3)))
    return p, n


def parallel_planes(rng, scale=1.0):
    """Two antipodal fingers on parallel faces (S_i a couple), the third anywhere."""
    axis = unit(rng.normal(size=3))
    half = scale * rng.uniform(0.2, 1.0)
    off = rng.normal(size=(2, 3)) * 0.3 * scale
    off -= np.outer(off @ axis, axis)
    p = np.stack([half * axis + off[0], -half * axis + off[1],
                  unit(rng.normal(size=3)) * scale])
    n3 = unit(-p[2] + 0.5 * rng.normal(size=3))
    return p, np.stack([-axis, axis, n3])


def planes_at_infinity(rng, scale=1.0):
    """Draw normals parallel to one plane: the tangent planes meet at infinity."""
    z = unit(rng.normal(size=3))
    n = rng.normal(size=(3, 3))
    n = unit(n - np.outer(n @ z, z))
    p = rng.normal(size=(3, 3)) * scale
    return p, n


KINDS = {'generic': generic, 'parallel': parallel_planes, 'infinity': planes_at_infinity}


def random_grasp(rng, kind='generic', scale=1.0, min_margin=WELL_CONDITIONED):
    """Draw a grasp of the given kind whose margin exceeds ``min_margin`` (retries)."""
    for _ in range(1000):
        p, n = KINDS[kind](rng, scale)
        try:
            g = Grasp(p, n)
        except GraspError:
            continue
        if g.margin >= min_margin:
            return p, n
    raise RuntimeError(f'no {kind} grasp with margin {min_margin} found')


@st.composite
def grasps(draw, kinds=tuple(KINDS)):
    """Hypothesis strategy: ``(points, normals, wrench, rng_seed)`` of a good grasp."""
    seed = draw(st.integers(0, 2**32 - 1))
    kind = draw(st.sampled_from(kinds))
    rng = np.random.default_rng(seed)
    p, n = random_grasp(rng, kind)
    w = rng.normal(size=6) * np.array([10, 10, 10, 1, 1, 1])
    return p, n, w, seed
