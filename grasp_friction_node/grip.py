"""
Minimum normal forces: the grip-force problem with exact friction cones.

With the decomposition of :class:`~grasp_friction_node.Grasp` (eq. 11), the friction
finger ``i`` must supply is affine in the normal forces,
``F_i(N) = -P_i(Phi) - sum_j N_j P_i(nu_j)``; in the tangent frame of finger ``i`` its
force is ``f_i(N) = g_i + G_i N`` (:meth:`Grasp.friction_affine`). The squeeze changes the
equilibrium, so ``N_i = |P_i(Phi)| / mu`` is not the answer in general. This module solves,
exactly (second-order cones, no linearised pyramid),

    minimise   objective(N)
    subject to |F_i(N)| <= (mu_i / s) N_i,   N_min <= N_i <= N_max,   i = 1, 2, 3,

with ``objective`` one of

- ``'sum'`` (default): least total squeeze ``N_1 + N_2 + N_3``;
- ``'max'``: least largest force ``max_i N_i``; the minimiser is not unique in general
  (only the largest force is fixed), so among the minimisers the one with the least total
  is returned (lexicographic ``(max, sum)``);
- ``'equal'``: one actuator, ``N_1 = N_2 = N_3``.

Definitions (see ``docs/grip.md`` for the reasoning):

- ``friction_use_i = |F_i| / (mu_i N_i)``: the fraction of the friction available at
  finger ``i`` (physical coefficient, no safety factor) that the grip uses; ``0`` for an
  idle finger (``N_i = 0`` and ``F_i = 0``).
- ``slip_margin_i = 1 - friction_use_i``: how far finger ``i`` is from slipping, as the
  fraction of its friction still unused. ``1``: no friction needed; ``0``: on the verge of
  slipping; negative: slipping. An optimal grip has ``slip_margin_i >= 1 - 1/s``, with
  equality at every finger whose cone constraint is active. Dimensionless, so it compares
  fingers and loads of any size, and it is exactly the quantity the safety factor bounds.
- ``required_mu``: the smallest common friction coefficient ``mu`` with which the load can
  be held within the force limits (safety factor 1): the minimum over the allowed forces
  of ``max_i |F_i| / N_i``. ``0`` where any ``mu > 0`` will do with enough squeeze (the
  infimum, approached as the forces grow). With the safety factor, the problem is
  feasible for a common ``mu`` iff ``mu / s >= required_mu``. For ``'equal'`` the forces
  are restricted to equal ones.
- Best effort: when no forces satisfy every cone (``status == 'infeasible'``), the forces
  returned minimise the worst ratio ``|F_i| / (mu_i N_i)`` within the limits (for
  ``'equal'``, among equal forces); ``best_effort`` is ``True``. The minimum is unique but
  the minimiser need not be (only the worst fingers are pinned), so for ``'sum'`` and
  ``'max'`` the command is the least total squeeze among the minimisers (exact where the
  active-set walk settles it, else with the ratio widened by ``BEST_EFFORT_SLACK``,
  1e-11 relative). With ``max_force = inf``
  the minimum may only be approached as the forces grow without bound; then there is no
  finite least-bad command and the forces are NaN (set ``max_force``).
- Feasibility tolerance: let ``rho*`` be the minimum over the allowed forces of
  ``max_i |F_i| / ((mu_i / s) N_i)``; the problem is feasible iff ``rho* <= 1``. Members
  with ``|rho* - 1| <= FEASIBILITY_TOLERANCE`` are on the boundary and may be reported
  either way; elsewhere the status is exact.

"""

from dataclasses import dataclass, field
import math
import reprlib
import struct

import numpy as np

from . import _barrier, _ratio_newton, _socp, _walk
from .errors import GraspError

#: The objectives :func:`min_normal_forces` offers.
OBJECTIVES = ('sum', 'max', 'equal')

#: Relative width of the feasibility boundary: see the module docstring.
FEASIBILITY_TOLERANCE = 1e-7

#: A grasp with a slope ``mu_i / s`` below this is solved on cones of this slope, its
#: friction rows divided to match (thin cones: see :func:`_thin_cones`).
MIN_SLOPE = 0.1

#: The least slope ``mu_i / s`` accepted: friction that small holds nothing. Below it the
#: thin cones' divided rows (up to ``MIN_SLOPE / MU_MIN`` times the load's) lose the
#: answer: slopes of 1e-8 beside 0.5 gave NaN forces (a review), 1e-160 overflowed.
MU_MIN = 1e-6

#: The largest slope ``mu / s`` accepted: a cone that wide constrains nothing a physical
#: contact has (rubber is ~1-2). Far beyond it the solvers lose the answer: a finger at
#: ``mu = 1e9`` beside 0.5 made a batch's ``'max'`` infeasible, and a common ``mu = 1e55``
#: gave forces 160 times the least (a review); at 1e6 beside a thin cone one ``'max'`` in 24
#: came out above the answer with 1e2.
MU_MAX = 1e3

#: Status strings.
OPTIMAL, INFEASIBLE, INVALID = 'optimal', 'infeasible', 'invalid'

# Cone constraints of a returned optimal solution hold to this relative tolerance.
_CONE_TOL = 1e-10

#: A finger whose friction and normal force are both below this fraction of the largest
#: force in the grip (friction or normal) is idle: its ``friction_use`` is 0 (not the ratio
#: of two round-off errors). (Forces against forces: a finger with a huge ``mu_i`` had
#: made the others' ``mu_j N_j`` look negligible, and their use read 0.)
IDLE = 1e-9

#: Resolution of ``required_mu``: smaller values are reported as 0 ("any mu > 0 will do
#: with enough squeeze"). Forces without an upper limit are capped at ``1e6`` times the
#: load's friction scale when it is computed (:data:`_socp.CAP`), so an infimum that is
#: only approached as the squeeze grows is found to about ``1e-6``.
ZERO_MU = 1e-5
_ZERO_MU = ZERO_MU


@dataclass(frozen=True)
class GripResult:
    """
    Minimum normal forces for one grasp or a batch (leading axes ``...``).

    Attributes
    ----------
    normal_forces : ndarray, shape (..., 3)
        ``N_i`` [N]; best-effort forces where infeasible (see ``best_effort``).
    friction_wrenches : ndarray, shape (..., 3, 6)
        ``F_i`` at those forces [N, N·m], moment about the frame origin, so that
        ``load + sum_i N_i nu_i + sum_i F_i = 0`` (eq. 2).
    status : str or ndarray of str, shape (...)
        ``'optimal'``, ``'infeasible'`` (best-effort forces), or ``'invalid'`` (a batch
        member whose grasp is not OK; its numbers are NaN); :func:`optimal_batch` also
        gives ``'unsolved'``.
    slip_margin : ndarray, shape (..., 3)
        ``1 - |F_i| / (mu_i N_i)``: fraction of finger ``i``'s friction left unused
        (0: about to slip; negative: slipping; NaN where the forces are NaN).
    friction_use : ndarray, shape (..., 3)
        ``|F_i| / (mu_i N_i)`` (0 for an idle finger, NaN where the forces are NaN).
    required_mu : float or ndarray, shape (...)
        Smallest common friction coefficient that holds the load within the force limits
        (safety factor 1; 0 if any ``mu > 0`` does with enough squeeze).
    best_effort : bool or ndarray of bool, shape (...)
        The forces are the least-bad command of an infeasible problem.
    iterations : int or ndarray of int, shape (...)
        Solver iterations (interior-point plus Newton steps).
    objective : str
        The objective solved.
    warm_start : object
        Pass as ``warm_start`` to the next call (same grasp, nearby load) to start from
        this solution.

    """

    normal_forces: np.ndarray
    friction_wrenches: np.ndarray
    status: object
    slip_margin: np.ndarray
    friction_use: np.ndarray
    best_effort: object
    iterations: object
    objective: str
    warm_start: object = None
    _required: object = field(default=None, repr=False, compare=False)

    @property
    def required_mu(self):
        """
        Smallest common friction coefficient holding the load (see the class doc).

        It is a second (quasi-convex) problem, solved on first access (warm-started like
        the forces) and then stored: a caller that does not read it does not pay for it.

        """
        r = self._required
        if isinstance(r, _Lazy):
            r = r()
            object.__setattr__(self, '_required', r)
        return r


class _Lazy(tuple):
    """A deferred ``required_mu`` computation ``(fn, *args)`` (called once)."""

    # (a tuple: made in C, a third of the cost of a closure and an object on the 1 kHz path)
    __slots__ = ()

    def __call__(self):
        """Compute the value."""
        return self[0](*self[1:])


class _Warm:
    """Warm-start token: the previous solution's active sets and points."""

    __slots__ = ('shape', 'objective', 'main', 'ratio', 'ratio_alt', 'sens')

    def __init__(self, shape, objective, main, ratio, ratio_alt=None, sens=None):
        self.shape = shape
        self.objective = objective
        self.main = main        # single: (pattern, x scaled to N) or None; batch: (codes, x)
        self.ratio = ratio      # single: (pattern, x = (N, rho)) or None
        # single: the ratio solution before the last one with another active set; the
        # least-bad point can jump between two distant minimisers as the load moves
        self.ratio_alt = ratio_alt
        # single, the 1 kHz path: the last vertex or edge solve's step data (its pred)
        self.sens = sens

    def __repr__(self):
        """Short description."""
        return f'<grip warm start, shape={self.shape}, objective={self.objective!r}>'


# ------------------------------------------------------------------------------------
# Argument checks
# ------------------------------------------------------------------------------------
def _brief(value):
    """``repr(value)``, abbreviated (an argument in an error message can be huge)."""
    return reprlib.repr(value)


def _per_finger(value, name, shape):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise GraspError(f'Expected `{name}` to be a number or an array of numbers, '
                         f'got {_brief(value)}.') from None
    try:
        return np.broadcast_to(arr if arr.ndim else arr[()], shape + (3,)) if arr.ndim \
            else np.broadcast_to(arr, shape + (3,))
    except ValueError:
        raise GraspError(f'Expected `{name}` to be a scalar or to broadcast to '
                         f'{shape + (3,)}, got shape {arr.shape}.') from None


def _check(grasp, mu, safety_factor, min_force, max_force, objective, warm_start):
    if not isinstance(objective, str) or objective not in OBJECTIVES:
        raise GraspError(f'Unknown `objective` {objective!r}; expected one of '
                         f'{", ".join(map(repr, OBJECTIVES))}.')
    shape = grasp.shape
    mu = _per_finger(mu, 'mu', shape)
    if not (np.isfinite(mu).all() and (mu > 0).all()):
        bad = mu[~(np.isfinite(mu) & (mu > 0))].ravel()[0]
        raise GraspError(f'`mu` must be finite and > 0, got {float(bad)!r}.')
    try:
        s = float(safety_factor)
    except (TypeError, ValueError, OverflowError):
        raise GraspError(f'Expected `safety_factor` to be a number, got '
                         f'{_brief(safety_factor)}.') from None
    if not (math.isfinite(s) and s >= 1.0):
        raise GraspError(f'`safety_factor` must be finite and >= 1, got {s!r}.')
    if not (mu / s >= MU_MIN).all():
        raise GraspError(f'`mu` / `safety_factor` must be at least {MU_MIN:g} (friction that '
                         f'small holds nothing), got {float(mu.min()) / s!r}.')
    if not (mu / s <= MU_MAX).all():
        raise GraspError(f'`mu` / `safety_factor` must be at most {MU_MAX:g} (no contact has '
                         f'friction that large), got {float(mu.max()) / s!r}.')
    lo = _per_finger(min_force, 'min_force', shape)
    hi = _per_finger(max_force, 'max_force', shape)
    if not (np.isfinite(lo).all() and (lo >= 0).all()):
        bad = lo[~(np.isfinite(lo) & (lo >= 0))].ravel()[0]
        raise GraspError(f'`min_force` must be finite and >= 0, got {float(bad)!r}.')
    if np.isnan(hi).any() or not (hi > 0).all():
        bad = hi[~(hi > 0)].ravel()[0]
        raise GraspError(f'`max_force` must be > 0 (inf allowed), got {float(bad)!r}.')
    if (lo > hi).any():
        raise GraspError(f'`min_force` must not exceed `max_force`, got '
                         f'{float(lo[lo > hi].ravel()[0])!r} > {float(hi[lo > hi].ravel()[0])!r}.')
    if objective == 'equal':
        # one actuator: its force must lie within every finger's limits
        L, U = lo.max(axis=-1), hi.min(axis=-1)
        if (L > U).any():
            raise GraspError("objective 'equal' needs one force within every finger's "
                             'limits: the largest `min_force` must not exceed the least '
                             f'`max_force`, got {float(L[L > U].ravel()[0])!r} > '
                             f'{float(U[L > U].ravel()[0])!r}.')
    if warm_start is not None and not isinstance(warm_start, _Warm):
        raise GraspError('`warm_start` must be None or the `warm_start` of a previous '
                         f'GripResult, got {type(warm_start).__name__}.')
    return mu, s, lo, hi


_NUMBER = (int, float)
#: Largest load component accepted [N, N·m]: far beyond any physical load, and small enough
#: that the solvers' squares of it stay finite (at ~1e155 they overflowed to inf or NaN).
LOAD_MAX = 1e100


def _floats3(value):
    """Return ``value`` as 3 floats if it is a number or a ``(3,)`` float array, else None."""
    t = type(value)
    if t is float or t is int:
        v = float(value)
        return [v, v, v]
    if t is np.ndarray and value.shape == (3,) and value.dtype == float:
        return value.tolist()
    return None


def _check_single(grasp, load, mu, safety_factor, min_force, max_force, objective,
                  warm_start):
    """
    Check the arguments for one grasp; return lists of floats.

    Fast for plain numbers and for per-finger ``(3,)`` float arrays (the node passes its
    ``mu`` so): Python comparisons only; anything else, and any value that fails them, goes
    through :func:`_check`, which raises the right message.
    """
    if (type(mu) in _NUMBER and type(safety_factor) in _NUMBER
            and type(min_force) in _NUMBER and type(max_force) in _NUMBER
            and type(objective) is str):
        try:
            m, s, lo, hi = float(mu), float(safety_factor), float(min_force), float(max_force)
        except OverflowError:           # an int beyond float64: the full checks say which
            m = s = lo = hi = math.nan
        good = (objective in OBJECTIVES and 0.0 < m < math.inf and 1.0 <= s < math.inf
                and MU_MIN <= m / s <= MU_MAX
                and 0.0 <= lo < math.inf and lo <= hi and hi > 0.0
                and (warm_start is None or isinstance(warm_start, _Warm)))
        if not good:
            # the full checks raise the right message
            _check(grasp, mu, safety_factor, min_force, max_force, objective, warm_start)
        mu3, lo3, hi3 = [m, m, m], [lo, lo, lo], [hi, hi, hi]
    elif ((mu3 := _floats3(mu)) is not None and (lo3 := _floats3(min_force)) is not None
          and (hi3 := _floats3(max_force)) is not None
          and type(safety_factor) in _NUMBER and type(objective) is str):
        try:
            s = float(safety_factor)
        except OverflowError:           # (the full checks below raise the message)
            s = math.nan
        good = (objective in OBJECTIVES and 1.0 <= s < math.inf
                and (warm_start is None or isinstance(warm_start, _Warm)))
        for i in range(3):
            m, lo, hi = mu3[i], lo3[i], hi3[i]
            good = good and (0.0 < m < math.inf and MU_MIN <= m / s <= MU_MAX
                             and 0.0 <= lo < math.inf
                             and lo <= hi and hi > 0.0)
        if objective == 'equal' and good:
            good = max(lo3) <= min(hi3)
        if not good:
            _check(grasp, mu, safety_factor, min_force, max_force, objective, warm_start)
    else:
        mu_a, s, lo_a, hi_a = _check(grasp, mu, safety_factor, min_force, max_force,
                                     objective, warm_start)
        mu3, lo3, hi3 = mu_a.tolist(), lo_a.tolist(), hi_a.tolist()
    if type(load) is np.ndarray and load.shape == (6,) and load.dtype == float:
        ld = load.tolist()
    else:
        ld = _check_load(grasp, load).tolist()
    # (each compared: max() passes over a NaN that is not first)
    if not (-LOAD_MAX <= ld[0] <= LOAD_MAX and -LOAD_MAX <= ld[1] <= LOAD_MAX
            and -LOAD_MAX <= ld[2] <= LOAD_MAX and -LOAD_MAX <= ld[3] <= LOAD_MAX
            and -LOAD_MAX <= ld[4] <= LOAD_MAX and -LOAD_MAX <= ld[5] <= LOAD_MAX):
        _load_error(ld)
    return ld, mu3, s, lo3, hi3


def _check_load(grasp, load):
    try:
        w = np.asarray(load, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise GraspError(f'Expected `load` to be an array of numbers, got '
                         f'{_brief(load)}.') from None
    shape = grasp.shape
    if w.ndim == 0 or w.shape[-1] != 6 or (not shape and w.ndim != 1):
        want = '(6,)' if not shape else f'(6,) or {shape + (6,)}'
        raise GraspError(f'Expected `load` to have shape {want}, got {w.shape}.')
    try:
        w = np.broadcast_to(w, shape + (6,))
    except ValueError:
        raise GraspError(f'Expected `load` to have shape (6,) or {shape + (6,)}, '
                         f'got {w.shape}.') from None
    if not (np.abs(w) <= LOAD_MAX).all():
        _load_error(w)
    return w


def _load_error(w):
    w = np.asarray(w, dtype=float)
    if not np.isfinite(w).all():
        raise GraspError('`load` must be finite.')
    raise GraspError(f'`load` components must be at most {LOAD_MAX:g} in magnitude (N, N·m), '
                     f'got {float(np.abs(w).max()):g}.')


def _affine(grasp, load):
    """
    Return ``(g, G)`` of ``friction_affine``; for a batch with bad members, computed here.

    (``friction_affine`` decomposes the normal lines, which are NaN for an invalid member,
    and raises; the same formula is applied with those members' lines zeroed, their rows
    coming out NaN from the decomposition.)

    """
    if not grasp.shape or np.all(np.asarray(grasp.status) == 0):
        return grasp.friction_affine(load)
    T = grasp.tangent_frames
    nu = np.nan_to_num(grasp.nu)
    cols = np.stack([grasp.decompose(nu[..., j, :])[..., :3] for j in range(3)], axis=-1)
    with np.errstate(all='ignore'):
        G = -np.einsum('...iad,...idj->...iaj', T, cols)
        g = -np.einsum('...iad,...id->...ia', T, grasp.decompose(load)[..., :3])
    return g, G


# ------------------------------------------------------------------------------------
# Public entry point
# ------------------------------------------------------------------------------------
def min_normal_forces(grasp, load, mu, *, safety_factor=1.0, min_force=0.0,
                      max_force=math.inf, objective='sum', warm_start=None):
    """
    Smallest normal forces that hold ``load`` without slipping, exact friction cones.

    Parameters
    ----------
    grasp : Grasp
        One grasp or a batch (shape ``(...)``).
    load : array-like, shape (6,) or (..., 6)
        External wrench ``Phi`` on the object [N, N·m], moment about the frame origin;
        broadcast over the batch.
    mu : float or array-like, shape (3,) or (..., 3)
        Friction coefficient, one for all fingers or one each; finite and > 0.
    safety_factor : float
        ``s >= 1``: the cones are ``|F_i| <= (mu_i / s) N_i``.
    min_force, max_force : float or array-like, shape (3,) or (..., 3)
        Limits on each ``N_i`` [N]; ``0 <= min_force <= max_force``, ``max_force`` may be
        ``inf``.
    objective : {'sum', 'max', 'equal'}
        What to minimise (see the module docstring).
    warm_start : object, optional
        ``GripResult.warm_start`` of a previous call on the same grasp (any load): the
        solver starts from that solution's active set, which is much faster when the
        load has changed little. The answer does not depend on it.

    Returns
    -------
    GripResult

    Raises
    ------
    GraspError
        A bad argument (the message names it), including a bad ``load``; or, for a single
        grasp, a grasp whose status is not OK.

    Examples
    --------
    The paper's Example 2: a unit cylinder held at 120 degrees, its weight 10 N along -z.
    Each finger carries a third of the weight by friction, so ``N_i = (10/3) / mu``:

    >>> import numpy as np
    >>> from grasp_friction_node import Grasp
    >>> a = np.radians([0, 120, 240])
    >>> p = np.stack([np.cos(a), np.sin(a), 0 * a], axis=1)
    >>> r = min_normal_forces(Grasp(p, -p), [0, 0, -10, 0, 0, 0], 0.5)
    >>> r.status, r.normal_forces.round(6)
    ('optimal', array([6.666667, 6.666667, 6.666667]))

    """
    return _solve(grasp, load, mu, safety_factor, min_force, max_force, objective, warm_start)


def _solve(grasp, load, mu, safety_factor, min_force, max_force, objective, warm_start):
    """:func:`min_normal_forces` with positional arguments (``Grasp``'s method calls it)."""
    if not grasp._shape:
        ld, mu3, s, lo3, hi3 = _check_single(grasp, load, mu, safety_factor, min_force,
                                             max_force, objective, warm_start)
        if min(mu3) < MIN_SLOPE * s:
            return _thin_cones(grasp, ld, mu3, s, lo3, hi3, objective, warm_start)
        if warm_start is not None and (warm_start.shape != () or
                                       warm_start.objective != objective):
            warm_start = None
        res = _single(grasp, ld, mu3, s, lo3, hi3, objective, warm_start)
        if hi3[0] + hi3[1] + hi3[2] < math.inf:
            # (the 1 kHz path: _single_limited inline)
            res = _limits_in_the_way(grasp, ld, mu3, s, lo3, hi3, objective, warm_start, res)
        return res
    mu, s, lo, hi = _check(grasp, mu, safety_factor, min_force, max_force, objective,
                           warm_start)
    load = _check_load(grasp, load)
    if warm_start is not None and (warm_start.shape != grasp.shape
                                   or warm_start.objective != objective):
        warm_start = None
    return _batch(grasp, load, mu, s, lo, hi, objective, warm_start)


def _one(grasp, ld, mu3, s, lo3, hi3, objective, warm):
    """One grasp, checked arguments as lists of floats: thin cones or :func:`_single`."""
    if min(mu3) < MIN_SLOPE * s:
        return _thin_cones(grasp, ld, mu3, s, lo3, hi3, objective, warm)
    if warm is not None and (warm.shape != () or warm.objective != objective):
        warm = None
    return _single_limited(grasp, ld, mu3, s, lo3, hi3, objective, warm)


def _single_limited(grasp, ld, mu3, s, lo3, hi3, objective, warm, prep=None, rows=None):
    """:func:`_single`, again with the true limits where a clamped one was in the way."""
    res = _single(grasp, ld, mu3, s, lo3, hi3, objective, warm, prep=prep, rows=rows)
    if hi3[0] + hi3[1] + hi3[2] < math.inf:
        res = _limits_in_the_way(grasp, ld, mu3, s, lo3, hi3, objective, warm, res, prep,
                                 rows)
    return res


def _limits_in_the_way(grasp, ld, mu3, s, lo3, hi3, objective, warm, res, prep=None,
                       rows=None):
    """Return ``res``, or the answer with the true limits if a clamped one is in the way."""
    n0, n1, n2 = res.normal_forces.tolist()
    h = 1.0 + 1e-9
    if not (n0 <= hi3[0] * h and n1 <= hi3[1] * h and n2 <= hi3[2] * h
            and -math.inf < n0 + n1 + n2 < math.inf):
        # a limit treated as none (beyond CAP) is in the way after all: the true limits
        res2 = _single(grasp, ld, mu3, s, lo3, hi3, objective, warm, clamp=False,
                       prep=prep, rows=rows)
        if res.best_effort and objective != 'equal':
            # an infimum at an unbounded squeeze, and the solvers at the limit's own scale
            # lose their way (the audit's L: a worst friction use of 2.96 where 1.944 is
            # the least). Two commands within the limits, the least bad kept: that squeeze
            # as far as the limits allow (least bad to the load's share, ~1e-8 out there,
            # where every finger's force grows), and the answer with the limits lowered to
            # the largest the solvers take (where one finger's force stays finite)
            for cand in (_squeeze_to_the_limits(grasp, ld, mu3, lo3, hi3, objective, res,
                                                prep),
                         _at_the_solvers_scale(grasp, ld, mu3, s, lo3, hi3, objective,
                                               warm, prep, rows)):
                if cand is not None and not (max(res2.friction_use)
                                             <= max(cand.friction_use)):
                    res2 = cand
        res = res2
    return res


def _at_the_solvers_scale(grasp, ld, mu3, s, lo3, hi3, objective, warm, prep=None,
                          rows=None):
    """:func:`_single` with the upper limits lowered to ``CAP`` times the load's scale."""
    if prep is None:
        prep = grasp._tangent_affine()
    gf = _load_friction(prep[0], ld)
    r0, r1, r2 = (1.0, 1.0, 1.0) if rows is None else rows
    F0 = max(r0 * math.hypot(gf[0], gf[1]), r1 * math.hypot(gf[2], gf[3]),
             r2 * math.hypot(gf[4], gf[5]), lo3[0], lo3[1], lo3[2])
    cap = _socp.CAP * F0 * (1.0 - 1e-9)
    hic = [min(h, max(cap, a)) for h, a in zip(hi3, lo3)]
    if hic == list(hi3) or not F0 > 0.0:
        return None
    return _single(grasp, ld, mu3, s, lo3, hic, objective, warm, prep=prep, rows=rows)


def _squeeze_to_the_limits(grasp, ld, mu3, lo3, hi3, objective, res, prep=None):
    """
    Scale the best effort ``res`` (at an unbounded squeeze) to finite limits, or None.

    Its direction ``y`` is the token's (:func:`_socp.min_max_ratio`'s ``(ZERO, faces,
    y)``, kept where ``mu`` is common); the forces are ``t y`` with the largest ``t``
    the upper limits allow, clipped to the lower ones.
    """
    ratio = getattr(res.warm_start, 'ratio', None)
    if not (ratio and ratio[0] and ratio[0][0] == _socp.ZERO):
        return None
    y = ratio[0][2]
    ts = [h / v for h, v in zip(hi3, y) if v > 0.0]
    t = min(ts) if ts else math.inf
    if not 0.0 < t < math.inf:
        return None
    N = [min(max(v * t, a), b) for v, a, b in zip(y, lo3, hi3)]
    if prep is None:
        prep = grasp._tangent_affine()
    gf = _load_friction(prep[0], ld)
    return _finish_single(grasp, prep, gf, prep[1], N, mu3, INFEASIBLE, True,
                          res.required_mu, 0, objective, res.warm_start)


def _thin_cones(grasp, load, mu, s, lo, hi, objective, warm):
    """
    One grasp with a thin cone (a slope ``k_i = mu_i / s`` below ``MIN_SLOPE``).

    On thin cones ``|f_i| <= k_i N_i`` the solvers lose their way: a load held by a small
    total read as infeasible at a worst ratio of 42.6, a best effort came out 93x worse
    than the least bad (docs/grip.md, "Known issues", H and I). ``|f_i / c_i| <=
    MIN_SLOPE N_i`` with ``c_i = k_i / MIN_SLOPE`` is the same set: the same forces and
    friction uses (the best effort's weights ``mu_i`` are ``s MIN_SLOPE`` there, for every
    finger); the friction wrenches are ``c_i`` times its own. ``required_mu`` does not
    depend on ``mu``: it is solved on the rows as they are. (Slope 1 serves as well but
    converges more slowly.) The token is marked with the slopes: it warm-starts only this
    problem.
    """
    k = [mu[0] / s, mu[1] / s, mu[2] / s]
    key = ('thin', k[0], k[1], k[2])
    if warm is not None and (warm.shape != key or warm.objective != objective):
        warm = None
    c = [k[0] / MIN_SLOPE, k[1] / MIN_SLOPE, k[2] / MIN_SLOPE]
    m = [s * MIN_SLOPE] * 3
    aff = grasp._tangent_affine()
    A, G = aff[:2]              # rows 2 i + a of A, 6 i + 3 a + j of G
    kept = grasp._cache.get('thin')     # the last slopes' divided rows
    if kept is not None and kept[0] == key:
        prep = kept[1]
    else:
        prep = ([v / c[r // 12] for r, v in enumerate(A)],
                [v / c[r // 6] for r, v in enumerate(G)]) + aff[2:]
        grasp._cache['thin'] = (key, prep)
    # 'max' at the undivided problem's scale: at the divided one's, its forces are small
    # and the second stage stopped early (a review: 0.58 % above the least total)
    r = _single_limited(grasp, load, m, s, lo, hi, objective, warm, prep=prep,
                        rows=c if objective == 'max' else None)
    # (r is this call's alone, its arrays views of one new buffer: scaled in place)
    w = r.friction_wrenches
    w[0] *= c[0]
    w[1] *= c[1]
    w[2] *= c[2]
    r.warm_start.shape = key
    # required_mu does not depend on mu: solved on the rows as they are
    gf = _load_friction(A, load)
    F0 = max(math.hypot(gf[0], gf[1]), math.hypot(gf[2], gf[3]), math.hypot(gf[4], gf[5]),
             lo[0], lo[1], lo[2])
    N = r.normal_forces.tolist()
    # (the walk starts from this answer's forces, as for one grasp)
    guess = _Warm((), objective, (None, N) if math.isfinite(sum(N)) else None, None)
    r.__dict__['_required'] = 0.0 if F0 == 0.0 else _required_single(
        (gf, G, k, lo, hi), objective, F0, guess, scaled=False)
    return r


def optimal_batch(grasp, load, mu, *, safety_factor=1.0, min_force=0.0, max_force=math.inf,
                  objective='sum'):
    """
    :func:`min_normal_forces` on a batch, for callers that want only its optimal members.

    The members that the batched solve does not settle at once (the infeasible ones, and
    the few it cannot decide) get status ``'unsolved'`` and NaN forces: no feasibility
    decision, no best effort, which are most of a batch's time when some loads cannot be
    held (``required_mu`` is still there for every member, solved on first access). The
    offline replay uses it: it solves those pairs one by one, as the node does. Arguments
    and checks as :func:`min_normal_forces` (``grasp`` must be a batch).

    """
    if not grasp.shape:
        raise GraspError('grasp must be a batch for optimal_batch')
    mu, s, lo, hi = _check(grasp, mu, safety_factor, min_force, max_force, objective, None)
    load = _check_load(grasp, load)
    return _batch(grasp, load, mu, s, lo, hi, objective, None, settle=False)


# ------------------------------------------------------------------------------------
# One grasp (Python floats)
# ------------------------------------------------------------------------------------
def _load_friction(A, load):
    """``g`` (6 floats) for ``load`` (6 floats), ``A`` from ``Grasp._tangent_affine``."""
    (a00, a01, a02, a03, a04, a05, a10, a11, a12, a13, a14, a15, a20, a21, a22, a23,
     a24, a25, a30, a31, a32, a33, a34, a35, a40, a41, a42, a43, a44, a45, a50, a51,
     a52, a53, a54, a55) = A
    l0, l1, l2, l3, l4, l5 = load
    return [a00 * l0 + a01 * l1 + a02 * l2 + a03 * l3 + a04 * l4 + a05 * l5,
            a10 * l0 + a11 * l1 + a12 * l2 + a13 * l3 + a14 * l4 + a15 * l5,
            a20 * l0 + a21 * l1 + a22 * l2 + a23 * l3 + a24 * l4 + a25 * l5,
            a30 * l0 + a31 * l1 + a32 * l2 + a33 * l3 + a34 * l4 + a35 * l5,
            a40 * l0 + a41 * l1 + a42 * l2 + a43 * l3 + a44 * l4 + a45 * l5,
            a50 * l0 + a51 * l1 + a52 * l2 + a53 * l3 + a54 * l4 + a55 * l5]


def _single(grasp, load, mu, s, lo, hi, objective, warm, clamp=True, prep=None, rows=None):
    """
    One grasp; ``load``, ``mu``, ``lo``, ``hi`` are lists of floats.

    ``clamp``: a force limit beyond ``CAP`` times the load's friction scale counts as no
    limit for the solvers (their scaling breaks down out there; such a limit used to make
    a holdable load infeasible); the caller checks the answer against the true limits.
    ``prep``: the grasp's data (default ``grasp._tangent_affine()``); ``rows``: the
    divisors of its friction rows, to scale the problem as the undivided one is.
    """
    # the grasp's data as floats (built on its first solve, then cached)
    if prep is None:
        prep = grasp._tangent_affine()
    gf = _load_friction(prep[0], load)
    Gf = prep[1]
    k = [mu[0] / s, mu[1] / s, mu[2] / s]
    r0, r1, r2 = (1.0, 1.0, 1.0) if rows is None else rows
    F0 = max(r0 * math.sqrt(gf[0] * gf[0] + gf[1] * gf[1]),
             r1 * math.sqrt(gf[2] * gf[2] + gf[3] * gf[3]),
             r2 * math.sqrt(gf[4] * gf[4] + gf[5] * gf[5]), lo[0], lo[1], lo[2])
    if F0 == 0.0:
        # no load and no minimum force: nothing to hold
        return _finish_single(grasp, prep, gf, Gf, [0.0, 0.0, 0.0], mu, OPTIMAL, False, 0.0,
                              0, objective, _Warm((), objective, None, None))
    S = None
    if objective == 'sum' and warm is not None and warm.main is not None:
        pat = warm.main[0]
        S = _FAST_WARM.get(pat)
    if S is not None:
        # the 1 kHz path: all three cones (or two) were on their surfaces; unrolled Newton
        # from the previous forces, in newtons (no scaling needed)
        if len(S) == 3:
            out = _walk.vertex(gf, Gf, k, lo, hi, warm.main[1], F0, pred=warm.sens)
        else:
            out = _walk.edge_warm(gf, Gf, k, lo, hi, S, warm.main[1], F0, pred=warm.sens)
        if out is not None:
            N, f, its, sens = out
            token = _Warm((), objective, (pat, N), warm.ratio, sens=sens)
            return _finish_single(grasp, prep, gf, Gf, N, mu, OPTIMAL, False,
                                  _required_single((gf, Gf, k, lo, hi), objective, F0,
                                                   token, scaled=False),
                                  its, objective, token, f=f)
    sc = 1.0 / F0
    gs = [gf[0] * sc, gf[1] * sc, gf[2] * sc, gf[3] * sc, gf[4] * sc, gf[5] * sc]
    los = [lo[0] * sc, lo[1] * sc, lo[2] * sc]
    his = [hi[0] * sc, hi[1] * sc, hi[2] * sc]
    if clamp and not his[0] == his[1] == his[2] == math.inf:
        his = [v if v <= _socp.CAP else math.inf for v in his]
    # the 1 kHz path: warm start of 'sum' on the previous active set, unrolled
    if objective == 'sum' and warm is not None and warm.main is not None:
        pat, xw = warm.main
        N = None
        S = _faces(pat)
        if S is not None and S != (0, 1, 2):
            # faces only (no force limit active): the walk's Newton step and certificate
            out = _walk.walk(gs, Gf, k, (xw[0] * sc, xw[1] * sc, xw[2] * sc), S)
            if out is not None:
                N = _walk.settle(k, los, his, out[1], out[0], out[3], out[4])
                if N is not None:
                    f, its = out[3], out[2]
                    pat = _pattern(out[1])
        if N is None:
            N, f, its = _socp.fast_sum(gs, Gf, k, los, his, pat,
                                       [xw[0] * sc, xw[1] * sc, xw[2] * sc])
        if N is not None:
            return _scaled_answer(grasp, prep, gf, Gf, (gs, Gf, k, los, his), mu, F0,
                                  objective, pat, N, f, its, warm.ratio)
    walked = False
    if objective == 'sum' and _socp.WALK and (warm is None or (warm.main is None
                                                               and warm.ratio is None)):
        # cold: the active-set walk in floats settles most loads; else the general path
        out = _walk.cold_sum(gs, Gf, k, los, his)
        if out is not None:
            N, f, S, its = out
            return _scaled_answer(grasp, prep, gf, Gf, (gs, Gf, k, los, his), mu, F0,
                                  objective, _pattern(S), N, f, its,
                                  None)
        walked = True
    cones = _cones_of(gs, Gf, k, los, his)
    its = 0
    main_w = None
    early = None
    if objective == 'equal':
        t, feas = _socp.equal_forces(cones, _socp.SCALAR)
        N = [t, t, t] if feas else None
        if N is not None and not _cones_hold(cones, N):
            N = None
    else:
        mw = None
        if warm is not None and warm.main is not None:
            pat, xw = warm.main
            mw = (pat, [v * sc for v in xw])
        if (warm is not None and warm.main is None and warm.ratio is not None
                and max(mu) == min(mu)):
            # the previous load was infeasible: its warm ratio decides this one first (a
            # drifting infeasible load skips the main solve)
            early = _ratio(cones, k, objective, _ratio_warm(warm.ratio, sc, k),
                           _ratio_warm(warm.ratio_alt, sc, k))
            zero = early[3] is not None and early[3][0] == _socp.ZERO
            if not (early[0] > 1.0 + FEASIBILITY_TOLERANCE and (early[2] or zero)):
                early = None
        N = None
        if early is None:
            N, pat, its = _solve_main(cones, objective, mw, walk=not walked)
        if N is not None:
            main_w = (pat, [v * F0 for v in N]) if pat is not None else None
            N = N[:3]
    status, best, required = OPTIMAL, False, None
    ratio_w = warm.ratio if warm is not None else None
    held = None
    if N is None:
        # feasibility (and best effort) from the min-max ratio with weights mu/s; with a
        # common mu it is the required-friction problem scaled, so it shares its warm start
        common = max(mu) == min(mu)
        rw = ra = None
        if common and ratio_w is not None:
            rw = _ratio_warm(ratio_w, sc, k)
            ra = _ratio_warm(warm.ratio_alt, sc, k)
        if early is not None:
            rho, Nr, finite, rpat, it = early
        else:
            rho, Nr, finite, rpat, it = _ratio(cones, k, objective, rw, ra)
        its += it
        if common and rpat is not None:
            ratio_w = (rpat, [Nr[0] * F0, Nr[1] * F0, Nr[2] * F0, rho * k[0]])
        if rho <= 1.0 + FEASIBILITY_TOLERANCE and finite:
            # feasible after all (on the boundary, or the solver needed help): solve
            # again from the feasible point; on the boundary it is the answer itself
            N = held = Nr
            if objective != 'equal' and rho < 1.0 - FEASIBILITY_TOLERANCE:
                x2, pat2, it2 = _solve_main(cones, objective, None, start=Nr)
                its += it2
                if x2 is not None:
                    N = x2[:3]
                elif (x2 := _BARRIER[objective](cones, Nr)) is not None:
                    # the ratio's point is inside every cone, not least: the primal
                    # barrier from there (near the threshold the primal-dual methods lose
                    # their way, and this point had been returned, 13 % above the least)
                    N, it2, main_w = _barrier_taken(x2, F0)
                    its += it2
        elif (rho < 1.0 - FEASIBILITY_TOLERANCE and objective != 'equal'
              and (x2 := _main_as_batch(cones, objective)) is not None):
            # feasible: the ratios fall below one far out along the squeeze, where the
            # least-bad point lies, but the one-grasp interior points stopped (a finger
            # near its apex, the duals grown to ~1e2: a determinant cancelled to zero).
            # The batch's interior point, a batch of one, solves those
            N, it2 = x2
            its += it2
        elif (rho < 1.0 - FEASIBILITY_TOLERANCE and objective != 'equal'
              and (x2 := _barrier_far(cones, objective)) is not None):
            # and where that fails too: a finite point inside every cone (the ratio with
            # the forces capped), then the primal barrier from there
            N, it2, main_w = _barrier_taken(x2, F0)
            its += it2
        elif (objective != 'equal' and finite and rpat is None and rho < 1.0 + NEAR_ONE
              and (x2 := _phase_one_answer(cones, objective, Nr)) is not None):
            # the ratio, uncertified just above one, stopped short of its minimum (near
            # the threshold its interior point loses its way as the main one does): a
            # phase one by the barrier found forces with every cone slack after all
            N, it2, main_w = _barrier_taken(x2, F0)
            its += it2
        else:
            status, best = INFEASIBLE, True
            # best effort: weights mu_i (physical friction); the same minimiser, and
            # required_mu for free, when mu is common
            if common:
                Nb, fin_b, rho_b, w_b, pat_b = Nr, finite, rho, k, rpat
                r1 = rho * k[0]
                required = r1 if r1 > _ZERO_MU else 0.0
            else:
                rho_b, Nb, fin_b, pat_b, it = _ratio(cones, mu, objective, None)
                w_b = mu
                its += it
            if fin_b and objective != 'equal':
                Nb, it = _least_total(cones, w_b, rho_b, Nb, pat_b)
                its += it
            N = Nb if fin_b else [math.nan] * 3
    alt = None
    if warm is not None:
        # keep the other minimiser: the previous ratio solution if the active set changed
        old_r = warm.ratio
        changed = old_r is not None and ratio_w is not None and old_r[0] != ratio_w[0]
        alt = old_r if changed else warm.ratio_alt
    token = _Warm((), objective, main_w, ratio_w, alt)
    if status == OPTIMAL:
        held = [list(N)] + ([held] if held is not None else [])
    if required is None:
        required = _required_single((gs, Gf, k, los, his), objective, F0, token, at=held)
    N = [v * F0 for v in N]
    if best:
        # within the limits exactly (the iteration's point is inside to ~1e-11 of it)
        N = [min(max(v, a), b) for v, a, b in zip(N, lo, hi)]
    return _finish_single(grasp, prep, gf, Gf, N, mu, status, best, required, its,
                          objective, token)


def _scaled_answer(grasp, prep, gf, Gf, data, mu, F0, objective, pattern, N, f, its, ratio):
    """Return the result of a certified ``'sum'`` answer ``N``, friction ``f`` (both in 1/F0)."""
    Nu = [N[0] * F0, N[1] * F0, N[2] * F0]
    token = _Warm((), objective, (pattern, Nu), ratio)
    return _finish_single(grasp, prep, gf, Gf, Nu, mu, OPTIMAL, False,
                          _required_single(data, objective, F0, token), its, objective, token,
                          f=[f[0] * F0, f[1] * F0, f[2] * F0, f[3] * F0, f[4] * F0, f[5] * F0])


#: The least-total stage of a best effort allows the worst friction ratio to exceed its
#: minimum by this much (relative): the set where it is met exactly may have no interior.
BEST_EFFORT_SLACK = 1e-11
#: The slacks tried in turn where the interior point fails on the widened set.
BEST_EFFORT_LADDER = (BEST_EFFORT_SLACK, 1e-10, 1e-9)


#: Relaxations of ``N_i <= t`` tried in turn when the second stage of ``max`` fails.
STAGE2_RELAX = (1e-12, 1e-10, 1e-8)


def _least_total(cones, w, rho, N, pattern=None):
    """
    Least total squeeze among the least-bad commands (one grasp; ``sum`` and ``max``).

    The minimisers of the worst ratio ``max_i |f_i| / (w_i N_i)`` are not unique in
    general (only the worst finger's ratio is pinned), so the best effort is made unique
    by solving ``min sum N`` with cone slopes ``rho w_i``: by the walk, exactly, else by the
    interior point with the slopes widened by ``1 + BEST_EFFORT_SLACK``; ``N`` is kept where
    both fail, and where all three fingers are at the worst ratio (then the minimiser is
    the single point where the three cones of slope ``rho w_i`` touch, and the least-total
    problem is ill-posed there: its answer moves like the square root of the slack).
    ``pattern`` is the certified active set of ``(N, rho)`` in the ratio problem, if any:
    where it is a strict minimum, the minimiser is unique and ``N`` is the answer.

    """
    c0 = _socp.Cones(cones.g, cones.G, [rho * v for v in w], cones.lo, cones.hi)
    if pattern is not None:
        if _socp.strict_minimum(_socp.Cones(cones.g, cones.G, list(w), cones.lo, cones.hi),
                                _socp.RATIO, pattern, list(N) + [rho]):
            return N, 0
        # a face of minimisers. Newton ended on it where more constraints are active,
        # often the least total itself: a vertex or an edge of 'sum' at slopes rho w_i,
        # on the same active set or one element fewer (a finger whose friction does not
        # depend on the others' squeeze pins its force twice over)
        its = 0
        for cand in [pattern] + [pattern[:j] + pattern[j + 1:] for j in range(len(pattern))]:
            pat, x, it = _socp.active_newton(c0, _socp.SUM, cand, N, 3)
            its += it
            # N itself is least-bad: the least total is no larger, and as bad
            if pat is not None and sum(x) <= sum(N) * (1.0 + 1e-12) and max(
                    _socp.ratios(c0, x, _socp.SCALAR)) <= 1.0 + 1e-9:
                # (the set of least-bad commands has no interior, so this certificate can
                # pass away from the least total, on a face at ~zero load where the
                # multipliers grow large: the widened problem has the last word)
                return _least_widened(cones, w, rho, x, its)
    if _all_pinned(cones, w, rho, N):
        # every finger at the worst ratio: the minimiser is (generically) that single
        # point, and the iteration's value is the accurate one
        return _scaled_down(cones, w, rho, N), 0
    # at the least-bad ratio itself the set is often a single vertex, which the walk's
    # Newton steps reach exactly; the interior point needs the slack
    out = _socp._walk_sum(c0, start=N)
    if out is not None:
        return list(out[0]), out[2]
    its = 0
    top = (N[0] + N[1] + N[2]) * (1.0 + 1e-12)
    for slack in BEST_EFFORT_LADDER:
        # (the widened set can still be too thin for the interior point: a review found it
        # failing at 1e-11 and the iteration's point kept, 16 % above the least total,
        # where 1e-10 succeeds)
        r = rho * (1.0 + slack)
        c2 = _socp.Cones(cones.g, cones.G, [r * v for v in w], cones.lo, cones.hi)
        x, pat, it = _socp.solve_scalar(c2, _socp.SUM)
        its += it
        if x is not None and (pat is not None or _cones_hold(c2, x)) and sum(x[:3]) <= top:
            return list(x[:3]), its
    return N, its


def _least_widened(cones, w, rho, N, its):
    """Return the least total at slopes ``rho (1 + BEST_EFFORT_SLACK) w_i`` if below ``N``'s."""
    r = rho * (1.0 + BEST_EFFORT_SLACK)
    c2 = _socp.Cones(cones.g, cones.G, [r * v for v in w], cones.lo, cones.hi)
    x, pat, it = _socp.solve_scalar(c2, _socp.SUM)
    if x is not None and (pat is not None or _cones_hold(c2, x)) \
            and sum(x[:3]) < sum(N) * (1.0 - 1e-9):
        return list(x[:3]), its + it
    return N, its + it


def _scaled_down(cones, w, rho, N):
    """
    Scale ``N`` down to its lower limits where every ratio stays at ``rho`` (floats or arrays).

    Where the load's friction is negligible against the squeeze's, the ratios do not change
    when all forces are scaled: the least-bad forces form a ray, not a point, and its least
    total is where a lower limit binds (``t = max_i lo_i / N_i``). Kept only where the
    worst ratio at ``t N`` stays within ``1e-12`` of ``rho`` (exactly so for a zero load).
    """
    ops = _socp.BATCH if np.ndim(N[0]) else _socp.SCALAR
    with np.errstate(all='ignore'):
        t = np.max([np.divide(lo, v) for lo, v in zip(cones.lo, N)], axis=0)
        t = np.where(np.isfinite(t) & (t > 0.0), np.minimum(t, 1.0), 1.0)
        Nt = [t * v for v in N] if ops.batch else [float(t) * v for v in N]
        q = _socp.ratios(_socp.Cones(cones.g, cones.G, list(w), cones.lo, cones.hi), Nt, ops)
        keep = (t < 1.0) & (np.max(q, axis=0) <= rho * (1.0 + 1e-12))
    if not ops.batch:
        return Nt if keep else N
    return [np.where(keep, a, b) for a, b in zip(Nt, N)]


def _all_pinned(cones, w, rho, N):
    """Whether all three fingers are at the worst ratio ``rho`` (floats or arrays)."""
    f = cones.friction(N)
    out = True
    for i in range(3):
        q = np.hypot(f[i][0], f[i][1]) >= (1.0 - 1e-9) * rho * w[i] * N[i]
        out = out & q
    return out


#: At most this many members of a batch's later stages (the least total of best efforts,
#: the members deferred and then found feasible) go one by one, as one grasp: a batched
#: solve costs 0.05-0.1 s even for a few members (its iteration counts are fixed).
ONE_BY_ONE_TAIL = 16


def _least_total_batch(cones, w, rho, N, codes=None):
    """
    :func:`_least_total` for a batch (``N`` an array ``(B, 3)``, ``rho`` ``(B,)``).

    ``codes``: the ratio problem's certified active sets (-1 where none); where one makes
    ``N`` a strict minimum, the minimiser is unique and ``N`` the answer, as for one grasp.
    The others are solved batched, widened by ``BEST_EFFORT_SLACK``; where that fails, or
    where at most :data:`ONE_BY_ONE_TAIL` are left, one by one by :func:`_least_total`.
    """
    pinned = _all_pinned(cones, w, rho, [N[:, 0], N[:, 1], N[:, 2]])
    its = np.zeros(len(rho), int)
    # all three pinned: N is the answer (as one grasp), scaled down where it is a ray
    out = np.stack(_scaled_down(cones, w, rho, [N[:, 0], N[:, 1], N[:, 2]]), axis=-1)
    out = np.where(pinned[:, None], out, N)
    if codes is not None:
        cand = np.flatnonzero(~pinned & (codes >= 0))
        if cand.size:
            c1 = _socp.cones_subset(_socp.Cones(cones.g, cones.G, list(w), cones.lo,
                                                cones.hi), cand)
            unique = _ratio_newton.strict_at(c1, codes[cand], N[cand], rho[cand], _socp._BIT)
            pinned[cand[unique]] = True         # settled: N itself
    idx = np.flatnonzero(~pinned)
    if not idx.size:
        return out, its
    good = np.zeros(idx.size, bool)
    if idx.size > ONE_BY_ONE_TAIL:
        sub = _socp.cones_subset(cones, idx)
        r = rho[idx] * (1.0 + BEST_EFFORT_SLACK)
        c2 = _socp.Cones(sub.g, sub.G, [r * v for v in _socp._take(list(w), idx)], sub.lo,
                         sub.hi)
        x, solved, codes2, it = _socp.solve_batch(c2, _socp.SUM)
        x = np.stack(x[:3], axis=-1)
        # a certified active set, and no more than N's total (N itself is least-bad): the
        # batched interior point had stopped on this thin set at points up to 36 % above
        # the least total, its cones holding (a review); the others go one by one
        good = (solved & (codes2 >= 0) & _cones_hold_batch(c2, [x[:, 0], x[:, 1], x[:, 2]])
                & (x.sum(axis=1) <= N[idx].sum(axis=1) * (1.0 + 1e-12)))
        out[idx[good]] = x[good]
        its[idx] = it
    # where the widened problem fails too (its set can be thin: one finger at the worst
    # ratio), one by one as one grasp, whose walk finds the least total exactly; it had
    # kept the ratio iteration's point, up to 9 % above the least total
    wl = list(w)
    for j in idx[~good].tolist():
        cj = _socp.cones_member(cones, j)
        Nj, itj = _least_total(cj, [float(np.broadcast_to(v, rho.shape)[j]) for v in wl],
                               float(rho[j]), N[j].tolist())
        out[j] = Nj
        its[j] += itj
    return out, its


#: The vertex pattern: every cone on its surface.
_VERTEX = ((_socp.SURFACE, 0), (_socp.SURFACE, 1), (_socp.SURFACE, 2))


#: Warm patterns with an unrolled Newton step (vertex and edges), and their faces.
_FAST_WARM = {_VERTEX: (0, 1, 2)}
_FAST_WARM.update({tuple((_socp.SURFACE, i) for i in S): S for S in _walk.EDGES})
#: The active-set pattern of the faces ``S`` (the walk's vertex and edges).
_PATTERN_OF = {S: P for P, S in _FAST_WARM.items()}


def _pattern(S):
    """Return the pattern of the surfaces ``S`` (any order; the walk's sets looked up)."""
    return _PATTERN_OF.get(S) or tuple((_socp.SURFACE, i) for i in S)


def _faces(pattern):
    """Return the cone indices of a pattern of 2 or 3 surfaces only, else ``None``."""
    if len(pattern) in (2, 3) and all(el[0] == _socp.SURFACE for el in pattern):
        return tuple(el[1] for el in pattern)
    return None


def _ratio_warm(ratio_w, sc, k):
    """Scale the ratio problem's warm start ``(pattern, (N, rho))`` by ``sc``, slopes ``k``."""
    if ratio_w is None:
        return None
    pat_r, xr = ratio_w
    return (pat_r, [xr[0] * sc, xr[1] * sc, xr[2] * sc, xr[3] / k[0]])


def _main_as_batch(cones, objective):
    """Solve one grasp's main problem (float cones) as a batch of one: ``(N, its)`` or None."""
    with np.errstate(all='ignore'):
        x, solved, _, its, loose = _batch_main(_socp.batch_of_one(cones), objective, None)
    if not (solved[0] and not loose[0]):
        return None
    return [float(x[0][0]), float(x[1][0]), float(x[2][0])], int(np.sum(its))


#: Caps on the forces (scaled) under which :func:`_barrier_far` looks for a point inside
#: every cone: the least forces lie below the second (beyond it the load counts as held
#: only by an unbounded squeeze).
BARRIER_CAPS = (1e3, _socp.CAP / 10)


#: Relative bound on the excess total at which a barrier point not polished by Newton is
#: an answer (the barrier aims at 1e-10; rounding can end it before, at 3e-7 on the
#: review's hardest case: a thin cone, forces 1e4 times the load's).
BARRIER_GAP = 1e-6


def _barrier_answer(cones, x0):
    """
    ``min sum N`` from ``x0`` inside every cone (scaled): the primal barrier, then Newton.

    Fingers at a lower limit are moved inside it by a hair. The barrier's last point is
    polished by the certified Newton on the active set it shows (exact where that
    certifies; else Newton's converged point there if it is feasible, its multipliers
    non-negative, and no worse), else returned as it is where its bound on the excess
    total is within :data:`BARRIER_GAP` relative: strictly feasible, its total at most
    that far above the least. Returns ``(N, iterations, pattern)`` (the certified active
    set, or None) or None.
    """
    g, G, x = _inside(cones, x0)
    if x is None:
        return None
    k, lo, hi = cones.w, cones.lo, cones.hi
    out = _barrier.barrier_sum(g, G, k, lo, hi, x)
    if out is None:
        return None
    x, its, bound = out
    f = cones.friction(x)
    scale = max(1.0, x[0], x[1], x[2])
    total = (x[0] + x[1] + x[2]) * (1.0 + 1e-12)
    tried = set()
    for tol in (1e-6, 1e-4):
        # the active set the barrier's point shows (its slacks shrink like 1 / t)
        pat = [(_socp.SURFACE, i) for i in range(3)
               if k[i] * x[i] - math.hypot(*f[i]) <= tol * k[i] * x[i]]
        pat += [(_socp.LOWER, i) for i in range(3) if x[i] - lo[i] <= tol * scale]
        pat += [(_socp.UPPER, i) for i in range(3) if hi[i] - x[i] <= tol * scale]
        pat = tuple(pat)
        if not 2 <= len(pat) <= 3 or pat in tried:
            continue
        tried.add(pat)
        N1, _, it = _socp.fast_sum(g, G, k, lo, hi, pat, x, max_iter=20)
        its += it
        if N1 is not None and N1[0] + N1[1] + N1[2] <= total:
            return list(N1), its, pat
        # not certified: where the active rows nearly cancel, stationarity holds only
        # to ~1e-12 of its terms (2e-9 of terms of 2 000 on the audit's F). Newton's
        # converged point on that set, with multipliers of the right sign, feasible and
        # no worse than the barrier's, is kept instead (it is exact where the set is)
        try:
            x1, lam, it, conv = _socp.newton(cones, _socp.SUM, pat, x, _socp.SCALAR,
                                             max_iter=40)
            its += it
        except (ZeroDivisionError, ValueError, OverflowError):
            conv = False
        if (conv and all(v >= 0.0 for v in lam) and _cones_hold(cones, x1)
                and x1[0] + x1[1] + x1[2] <= total):
            return list(x1[:3]), its, None
    if not bound <= BARRIER_GAP * (x[0] + x[1] + x[2]):
        return None
    return x, its, None


def _flat(cones):
    """``g`` (6 floats) and ``G`` (18 floats) of ``cones``, finger-major."""
    return ([cones.g[i][a] for i in range(3) for a in range(2)],
            [cones.G[i][a][j] for i in range(3) for a in range(2) for j in range(3)])


def _inside(cones, x0):
    """Flat ``g``, ``G`` and ``x0`` moved inside its lower limits by a hair (None: cannot)."""
    g, G = _flat(cones)
    k, lo, hi = cones.w, cones.lo, cones.hi
    for nudge in (1e-6, 1e-9, 1e-12, 0.0):
        x = [max(v, lo[i] * (1.0 + nudge)) for i, v in enumerate(x0)]
        if _barrier.strictly_inside(g, G, k, lo, hi, x):
            return g, G, x
    return g, G, None


def _barrier_max_answer(cones, x0):
    """
    Lexicographic ``'max'`` from ``x0`` inside every cone (scaled), by the barrier.

    The least largest force ``t`` (its bound within :data:`BARRIER_GAP`), then the least
    total with every force below the barrier's ``t`` (:func:`_barrier_answer`). Returns
    ``(N, iterations, None)`` or None.
    """
    g, G, x = _inside(cones, x0)
    if x is None:
        return None
    out = _barrier.barrier_max(g, G, cones.w, cones.lo, cones.hi, x)
    if out is None:
        return None
    z, its, bound = out
    t = z[3]
    if not bound <= BARRIER_GAP * t:
        return None
    stage2 = _socp.Cones(cones.g, cones.G, cones.w, cones.lo, [min(h, t) for h in cones.hi])
    out2 = _barrier_answer(stage2, z[:3])
    if out2 is None:
        return z[:3], its, None
    return out2[0], its + out2[1], None


#: An uncertified worst ratio below ``1 + NEAR_ONE`` is checked by a phase one.
NEAR_ONE = 1e-2


def _phase_one_answer(cones, objective, N0):
    """
    :func:`_barrier_answer` (or ``'max'``'s) from a phase one's point, or None.

    :func:`_barrier.phase_one` from ``N0`` (scaled), the total kept below three times
    the largest finite squeeze (``CAP / 10`` each).
    """
    g, G = _flat(cones)
    N = _barrier.phase_one(g, G, cones.w, cones.lo, cones.hi, N0, 0.3 * _socp.CAP)
    if N is None:
        return None
    return _BARRIER[objective](cones, N)


def _barrier_far(cones, objective='sum'):
    """:func:`_barrier_answer` (or ``'max'``'s) where the ratio's infimum is at infinity."""
    its = 0
    for cap in BARRIER_CAPS:
        capped = _socp.Cones(cones.g, cones.G, cones.w, cones.lo,
                             [min(h, cap) for h in cones.hi])
        rho, N, finite, _, it = _ratio(capped, cones.w, 'sum', None)
        its += it
        if finite and rho < 1.0 - FEASIBILITY_TOLERANCE:
            out = _BARRIER[objective](cones, N)
            return None if out is None else (out[0], its + out[1], out[2])
    return None


#: The barrier's answer per objective (``'equal'`` has its closed form).
_BARRIER = {'sum': _barrier_answer, 'max': _barrier_max_answer}


def _barrier_taken(out, F0):
    """``(N, iterations, main token)`` of a barrier answer (a token where it certified)."""
    N, its, pat = out
    return N, its, (None if pat is None else (pat, [v * F0 for v in N]))


def _cones_of(g, G, k, lo, hi):
    """:class:`_socp.Cones` from flat lists (``g`` 6, ``G`` 18)."""
    return _socp.Cones([[g[0], g[1]], [g[2], g[3]], [g[4], g[5]]],
                       [[G[6 * i + 3 * a:6 * i + 3 * a + 3] for a in range(2)]
                        for i in range(3)], k, lo, hi)


def _required_single(data, objective, F0, token, scaled=True, at=None):
    """
    Deferred ``required_mu`` (common mu, s = 1), warm-started from ``token.ratio``.

    ``data`` is ``(g, G, k, lo, hi)``, scaled by ``1 / F0`` unless ``scaled`` is false
    (then scaled when computed: the 1 kHz path does not pay for it). ``at``: forces
    within the limits (scaled, a list of 3-lists) that hold the load; the friction they
    need bounds the answer from above.

    """
    return _Lazy((_required_compute, data, objective, F0, token, scaled, at))


def _required_compute(data, objective, F0, token, scaled, at=None):
    """Compute :func:`_required_single`'s value."""
    if scaled:
        cones = _cones_of(*data)
    else:
        g, G, k, lo, hi = data
        sc = 1.0 / F0
        cones = _cones_of([v * sc for v in g], G, k, [v * sc for v in lo],
                          [v * sc for v in hi])
    if any(_socp.CAP < h < math.inf for h in cones.hi):
        # a finite limit beyond the solvers' scale: the box with it lowered to CAP (the
        # least mu there bounds the answer from above, and is within ~1/CAP of it; at
        # the limit's own scale the ratio had lost its way: 6.33 where 0.874 holds)
        cones = _socp.Cones(cones.g, cones.G, cones.w, cones.lo,
                            [min(h, _socp.CAP) for h in cones.hi])
    rw = guess = None
    sc = 1.0 / F0
    if token.ratio is not None:
        pat, xr = token.ratio
        rw = (pat, [xr[0] * sc, xr[1] * sc, xr[2] * sc, xr[3]])
    elif token.main is not None and objective != 'equal':
        # cold: the walk starts from this load's own answer
        guess = [v * sc for v in token.main[1][:3]]
    rho1, N1, fin1, rpat, _ = _ratio(cones, [1.0, 1.0, 1.0], objective, rw, guess=guess)
    if rpat is None and fin1 and token.ratio is None and guess is not None:
        # uncertified at a finite point: the plain cold start, whose end point does
        # not depend on this load's answer (an infimum at an unbounded squeeze is
        # found exactly from any start: no second run)
        rho1, N1, _, rpat, _ = _ratio(cones, [1.0, 1.0, 1.0], objective, None)
    # the next call on this token's successors starts from here
    token.ratio = (rpat, [N1[0] * F0, N1[1] * F0, N1[2] * F0, rho1]) if rpat else None
    if at:
        # the friction of forces that hold the load is enough: an uncertified ratio (near
        # the threshold, forces far above the load) had come out 1e-4 above it, above mu
        unit = _socp.Cones(cones.g, cones.G, [1.0, 1.0, 1.0], cones.lo, cones.hi)
        for Na in at:
            rho1 = min(rho1, max(_socp.ratios(unit, Na, _socp.SCALAR)))
    return rho1 if rho1 > _ZERO_MU else 0.0


def _ratio(cones, w, objective, warm, alt=None, guess=None):
    """Min-max ratio with weights ``w`` on the scaled cones (see :func:`_socp.min_max_ratio`)."""
    c = _socp.Cones(cones.g, cones.G, list(w), cones.lo, cones.hi)
    if objective == 'equal':
        rho, t = _socp.min_max_ratio_1d(c, _socp.SCALAR)
        finite = t < math.inf
        return rho, [t, t, t], finite, None, 0
    return _socp.min_max_ratio(c, _socp.SCALAR, warm=warm, alt=alt, guess=guess)


def _cones_hold(cones, N, tol=_CONE_TOL):
    """Every cone holds at ``N`` to ``tol`` relative."""
    f = cones.friction(N)
    scale = max(1.0, max(abs(v) for v in N))
    for i in range(3):
        if math.hypot(*f[i]) - cones.w[i] * N[i] > tol * scale:
            return False
        if N[i] < cones.lo[i] - tol * scale or N[i] > cones.hi[i] + tol * scale:
            return False
    return True


def _solve_main(cones, objective, warm, start=None, walk=True):
    """``sum`` or lexicographic ``(max, sum)``; returns (x, pattern, iterations)."""
    if objective == 'sum':
        x, pat, its = _socp.solve_scalar(cones, _socp.SUM, warm=warm, start=start,
                                         walk=walk)
        if x is not None and pat is None and not _cones_hold(cones, x):
            x = None
        return x, pat, its
    # stage 1: least largest force
    w1, first, out = None, None, None
    alone = warm is not None and len(warm[0]) == 2
    if alone or warm is None and start is None:
        # one finger's cone alone sets it (about one cold case in ten; the pattern of its
        # cone and top row in the token): both stages exact
        alone = True
        xa = _max_alone(cones, warm[0][1][1] if warm is not None else 0)
        if xa is not None:
            return xa
    if warm is not None and len(warm[1]) == 4 and not alone:
        w1 = warm
        # the 1 kHz path: Newton on the previous vertex or edge, unrolled; a strict minimum
        # needs no second stage (below)
        out = _socp.max_newton(cones, warm[0], warm[1])
        if out is not None:
            if out[1]:
                return out[0], warm[0], out[2]
            first = out[0], warm[0], out[2]
    if first is None:
        first = _socp.solve_scalar(cones, _socp.MAX, warm=w1,
                                   start=None if start is None else start + [max(start)])
    x, pat, its = first
    if x is None:
        return None, None, its
    if pat is None:
        # uncertified: the lowest point of an edge for the largest finger, or its cone
        # alone? (exact)
        gf, Gf = _flat(cones)
        xe = _walk.least_largest_edge(gf, Gf, cones.w, cones.lo, cones.hi, x[:3])
        if xe is not None:
            return xe + [max(xe)], None, its
    if pat is not None and out is None and _socp.strict_minimum(cones, _socp.MAX, pat, x):
        # a strict minimum of the convex stage 1 is its only minimiser: the least total
        # among the least-largest commands is this point (stage 2's set is this point too,
        # with no interior, where the interior point and its polish fail)
        return x, pat, its
    if not alone:
        # one finger's cone alone sets the largest force? (not tried yet)
        xa = _max_alone(cones)
        if xa is not None:
            return xa[0], xa[1], its
    t = max(x[:3])
    if pat is not None and _socp.WALK:
        # the least total of all, where its largest force is the least largest (a
        # symmetric grasp's, say: every constraint active, the multipliers not unique), is
        # in stage 2's set and least on a larger one: the answer
        xs = _socp._walk_sum(cones)
        if xs is not None and max(xs[0]) <= t * (1.0 + 1e-12):
            return list(xs[0]) + [max(xs[0])], pat, its + xs[2]
    # stage 2: least total among the least-largest: 'sum' with N <= t
    hi2 = [min(h, t) for h in cones.hi]
    c2 = _socp.Cones(cones.g, cones.G, cones.w, cones.lo, hi2)
    w2 = None
    if pat is not None:
        p2 = _second_stage_pattern(pat)
        if p2 is not None:
            w2 = (p2, x[:3])
    x2, pat2, it2 = _socp.solve_scalar(c2, _socp.SUM, warm=w2, farkas=False)
    its += it2
    for relax in STAGE2_RELAX:
        if not (x2 is None or (pat2 is None and w2 is not None)):
            break
        # stage 2 or its warm guess failed: solve it from scratch. Its feasible set is thin
        # (N_i <= t, t the least largest force); it has an interior once the limit is
        # relaxed by a few ulps of t, or by more when t is an uncertified interior point's
        # value (then the answer moves like the square root of the relaxation)
        c2 = _socp.Cones(cones.g, cones.G, cones.w, cones.lo,
                         [min(h, t * (1.0 + relax)) for h in cones.hi])
        x3, pat3, it3 = _socp.solve_scalar(c2, _socp.SUM, farkas=False)
        its += it3
        if x3 is not None:
            x2, pat2 = x3, pat3
    if x2 is not None and (pat2 is not None or _cones_hold(cones, x2)):
        return list(x2) + [max(x2)], pat, its
    if pat is None and not _cones_hold(cones, x[:3]):
        return None, None, its
    return x, pat, its


def _max_alone(cones, first=0):
    """
    ``'max'`` by :func:`._walk.least_largest_alone`, finger ``first`` first, then the others.

    Returns ``(x, pattern, 0)`` as :func:`_solve_main` does (``x = (N, t)``, the pattern
    of that finger's cone and top row, for the token: a token without one reads as an
    infeasible load's, whose ratio is solved first), or None.
    """
    gf, Gf = _flat(cones)
    for j in (first, (first + 1) % 3, (first + 2) % 3):
        N = _walk.least_largest_alone(gf, Gf, cones.w, cones.lo, cones.hi, j)
        if N is not None:
            return N + [N[j]], ((_socp.SURFACE, j), (_socp.TOP, j)), 0
    return None


_PACK27 = struct.Struct('27d').pack_into
_new = object.__new__
_empty = np.empty
#: The buffer of one grasp's result (its last three entries unused).
_SHAPE56 = (5, 6)


def _finish_single(grasp, prep, g, G, N, mu, status, best, required, its, objective,
                   warm, f=None):
    """Assemble the result of one grasp (friction, wrenches, margins) in Python floats."""
    T, P = prep[2], prep[3]
    n0, n1, n2 = N
    if f is None:
        f = [g[r] + G[3 * r] * n0 + G[3 * r + 1] * n1 + G[3 * r + 2] * n2 for r in range(6)]
    f0, f1, f2, f3, f4, f5 = f
    (a0, a1, a2, b0, b1, b2, c0, c1, c2, d0, d1, d2, e0, e1, e2, h0, h1, h2) = T
    x0, y0, z0 = f0 * a0 + f1 * b0, f0 * a1 + f1 * b1, f0 * a2 + f1 * b2
    x1, y1, z1 = f2 * c0 + f3 * d0, f2 * c1 + f3 * d1, f2 * c2 + f3 * d2
    x2, y2, z2 = f4 * e0 + f5 * h0, f4 * e1 + f5 * h1, f4 * e2 + f5 * h2
    p0, q0, r0, p1, q1, r1, p2, q2, r2 = P
    sqrt = math.sqrt
    fa, fb, fc = sqrt(f0 * f0 + f1 * f1), sqrt(f2 * f2 + f3 * f3), sqrt(f4 * f4 + f5 * f5)
    ca, cb, cc = mu[0] * n0, mu[1] * n1, mu[2] * n2
    if ca > 0.0 and cb > 0.0 and cc > 0.0:
        # every finger pressing (the usual case): the ratios, unless idle
        idle = IDLE * max(fa, fb, fc, n0, n1, n2)
        use = [0.0 if fa <= idle and n0 <= idle else fa / ca,
               0.0 if fb <= idle and n1 <= idle else fb / cb,
               0.0 if fc <= idle and n2 <= idle else fc / cc]
    elif n0 == n0 and n1 == n1 and n2 == n2:
        use = _use_floats((fa, fb, fc), (ca, cb, cc), N)
    else:
        # no finite command (a best effort at an unbounded squeeze): no margins either
        use = [math.nan] * 3
    # one (5, 6) array for all the numbers, packed into its buffer; the fields are views
    # of it (rows: forces and margins, the three wrenches, the uses): no reshape
    a = _empty(_SHAPE56)
    _PACK27(a, 0, n0, n1, n2, 1.0 - use[0], 1.0 - use[1], 1.0 - use[2],
            x0, y0, z0, q0 * z0 - r0 * y0, r0 * x0 - p0 * z0, p0 * y0 - q0 * x0,
            x1, y1, z1, q1 * z1 - r1 * y1, r1 * x1 - p1 * z1, p1 * y1 - q1 * x1,
            x2, y2, z2, q2 * z2 - r2 * y2, r2 * x2 - p2 * z2, p2 * y2 - q2 * x2,
            use[0], use[1], use[2])
    return _result(a[0, 0:3], a[1:4], status, a[0, 3:6], a[4, 0:3], bool(best), int(its),
                   objective, warm, required)


def _result(normal_forces, friction_wrenches, status, slip_margin, friction_use,
            best_effort, iterations, objective, warm_start, required):
    """Make a :class:`GripResult` without the frozen dataclass's per-field ``__setattr__``."""
    r = _new(GripResult)
    # (item by item: half the time of update(zip(...)) on the 1 kHz path)
    d = r.__dict__
    d['normal_forces'] = normal_forces
    d['friction_wrenches'] = friction_wrenches
    d['status'] = status
    d['slip_margin'] = slip_margin
    d['friction_use'] = friction_use
    d['best_effort'] = best_effort
    d['iterations'] = iterations
    d['objective'] = objective
    d['warm_start'] = warm_start
    d['_required'] = required
    return r


def _use_floats(fn, cap, N):
    """:func:`_use` for one grasp (3 floats each)."""
    big = max(max(fn), max(N))
    use = [0.0, 0.0, 0.0]
    for i in range(3):
        if fn[i] <= IDLE * big and N[i] <= IDLE * big:
            pass
        elif cap[i] > 0.0:
            use[i] = fn[i] / cap[i]
        elif fn[i] > 0.0:
            use[i] = math.inf
    return use


def _use(fnorm, cap, N):
    """``|F_i| / (mu_i N_i)``, 0 for an idle finger (``|F_i|``, ``N_i`` below ``IDLE``)."""
    with np.errstate(all='ignore'):
        big = np.maximum(np.max(fnorm, axis=-1, keepdims=True),
                         np.max(N, axis=-1, keepdims=True))
        idle = (fnorm <= IDLE * big) & (N <= IDLE * big)
        use = np.where(fnorm > 0, fnorm / cap, 0.0)
        use = np.where((fnorm > 0) & ~(cap > 0), np.inf, use)
    return np.where(idle, 0.0, use)


# ------------------------------------------------------------------------------------
# Batches (numpy arrays)
# ------------------------------------------------------------------------------------
#: Status of the members :func:`optimal_batch` leaves alone.
UNSOLVED = 'unsolved'
#: A batch's statuses as codes into this array (object arrays of strings cost ~10 ms per
#: 100 000 members and step).
_STATUS = np.array([INVALID, OPTIMAL, INFEASIBLE, UNSOLVED])
_CODE = {v: i for i, v in enumerate(_STATUS.tolist())}
_OPT, _INF, _UNS = _CODE[OPTIMAL], _CODE[INFEASIBLE], _CODE[UNSOLVED]


def _within(N, hi):
    """Whether the forces ``N`` ``(..., 3)`` are finite and within ``hi`` (per member)."""
    N = np.asarray(N)
    return np.isfinite(N).all(axis=-1) & (N <= np.asarray(hi) * (1.0 + 1e-9)).all(axis=-1)


def _batch(grasp, load, mu, s, lo, hi, objective, warm, settle=True):
    shape = grasp.shape
    g, G = _affine(grasp, load)
    B = int(np.prod(shape))
    g = g.reshape(B, 3, 2)
    G = G.reshape(B, 3, 2, 3)
    mu = np.ascontiguousarray(mu.reshape(B, 3))
    lo = np.ascontiguousarray(lo.reshape(B, 3))
    hi = np.ascontiguousarray(hi.reshape(B, 3))
    ok = (np.asarray(grasp.status).reshape(B) == 0) & np.isfinite(g).all(axis=(1, 2)) \
        & np.isfinite(G).all(axis=(1, 2, 3))
    N = np.full((B, 3), np.nan)
    status = np.zeros(B, np.int8)     # codes into _STATUS: 0 invalid
    best = np.zeros(B, bool)
    required = np.full(B, np.nan)
    its = np.zeros(B, int)
    codes = np.full(B, -1, np.int64)
    xwarm = np.full((B, 4), np.nan)
    gn = np.sqrt(g[..., 0] * g[..., 0] + g[..., 1] * g[..., 1])     # (as one grasp)
    F0 = np.maximum(gn.max(axis=-1), lo.max(axis=-1))
    idle = ok & (F0 == 0)
    N[idle] = 0.0
    status[idle] = _OPT
    required[idle] = 0.0
    work = np.nonzero(ok & (F0 > 0))[0]
    one_by_one = np.zeros(B, bool)      # members the batch could not settle exactly
    if work.size:
        # thin cones (a slope mu_i / s below MIN_SLOPE): every cone of the member at the
        # slope MIN_SLOPE, finger i's friction rows divided by c_i (as for one grasp,
        # _thin_cones); the divided problem is scaled by its own F0w
        k = mu[work] / s
        thin = (k.min(axis=-1) < MIN_SLOPE)[:, None]
        c = np.where(thin, k / MIN_SLOPE, 1.0)
        F0w = np.maximum((gn[work] / c).max(axis=-1), lo[work].max(axis=-1))
        sc = 1.0 / F0w
        gs = g[work] / c[:, :, None] * sc[:, None, None]
        Gw = G[work] / c[:, :, None, None]
        k = np.where(thin, MIN_SLOPE, k)
        mu_d = k * s                # the best effort's weights mu_i, divided alike

        def comps(gw, Gw, w, lw, h):
            return _socp.Cones([[gw[:, i, a] for a in range(2)] for i in range(3)],
                               [[[Gw[:, i, a, j] for j in range(3)] for a in range(2)]
                                for i in range(3)],
                               [w[:, i] for i in range(3)], [lw[:, i] for i in range(3)],
                               [h[:, i] for i in range(3)])
        los = lo[work] * sc[:, None]
        his = hi[work] * sc[:, None]
        his = np.where(his > _socp.CAP, np.inf, his)    # as for one grasp (_single)
        cones = comps(gs, Gw, k, los, his)
        Nw = np.full((work.size, 3), np.nan)
        solved = np.zeros(work.size, bool)
        defer = None
        with np.errstate(all='ignore'):
            if objective == 'equal':
                t, feas = _socp.equal_forces(cones, _socp.BATCH)
                Nw[feas] = t[feas, None]
                solved = feas
            else:
                wm = None
                if warm is not None and warm.main is not None:
                    wc, wx = warm.main
                    wx = wx[work] * np.where(np.arange(wx.shape[1]) < 4, 1.0, 1.0)
                    wm = (wc[work], [wx[:, j] * sc for j in range(wx.shape[1])])
                # without force limits a member that the vertex and edge Newton leave is
                # nearly always infeasible (3 837 of 3 838 in the bench's batch; every
                # feasible one of 600 test grasps is certified there): its general
                # interior point, 40 iterations that cannot converge, waits until the
                # ratio problem has found it feasible (below)
                if objective == 'sum' and settle:
                    defer = ((los == 0.0) & np.isinf(his)).all(axis=1)
                x, solved, cw, it, loose = _batch_main(cones, objective, wm, defer=defer)
                one_by_one[work[loose]] = True
                if defer is not None:
                    few = np.flatnonzero(defer & ~solved)
                    if few.size <= ONE_BY_ONE_TAIL:
                        # a few: one by one below, as one grasp (~2 ms each, where the
                        # batched ratio problem and interior point cost ~0.1 s for a few)
                        one_by_one[work[few]] = True
                        solved[few] = True
                        defer = None
                if objective == 'sum':
                    # solved without a certified active set (the cones hold at the interior
                    # point's answer, a finger near its apex): 3.5e-8 off where one grasp's
                    # paths are exact (an audit's case); ~5 of 100 000 members
                    one_by_one[work[solved & (cw < 0)]] = True
                its[work] += it
                Nw = np.stack(x[:3], axis=-1)
                codes[work] = cw
                xwarm[work, :len(x)] = np.stack(x, axis=-1) * F0w[:, None]
            st = np.where(solved, _OPT, _INF).astype(np.int8)
            bw = np.zeros(work.size, bool)
            rest = np.nonzero(~solved)[0]
            if not settle:
                st[rest] = _UNS
                Nw[rest] = np.nan
            elif rest.size:
                sub = _socp.cones_subset(cones, rest)
                rho, Nr, fin, it, rcodes = _batch_ratio(sub, [v[rest] for v in cones.w],
                                                        objective)
                its[work[rest]] += it
                if defer is not None:
                    # deferred members feasible by the ratio (or within its tolerance of
                    # one): the general interior point, as without the deferral
                    back = np.nonzero(defer[rest] & (rho <= 1.0 + FEASIBILITY_TOLERANCE))[0]
                    if back.size <= ONE_BY_ONE_TAIL:
                        # a few (~6 in 100 000): one by one below, as one grasp (a batched
                        # interior point takes ~30 ms even for one member)
                        one_by_one[work[rest[back]]] = True
                    else:
                        idx = rest[back]
                        x2, s2, c2, it, _ = _batch_main(_socp.cones_subset(cones, idx),
                                                        objective, None)
                        its[work[idx]] += it
                        one_by_one[work[idx[s2 & (c2 < 0)]]] = True
                        got = idx[s2]
                        Nw[got] = np.stack(x2[:3], axis=-1)[s2]
                        codes[work[got]] = c2[s2]
                        xwarm[work[got], :3] = Nw[got] * F0w[got, None]
                        st[got] = _OPT
                        # where it fails (near the boundary it can, on a batch of other
                        # members than before: the ratio's point had been kept, its total
                        # 5.9e-5 above one grasp's, a review), one by one as one grasp
                        one_by_one[work[idx[~s2]]] = True
                    if back.size:
                        # (all of them settled: solved here or one by one below)
                        keep = np.ones(rest.size, bool)
                        keep[back] = False
                        rest, rho, Nr, fin, rcodes = (rest[keep], rho[keep], Nr[keep],
                                                      fin[keep], rcodes[keep])
                        sub = _socp.cones_subset(cones, rest)
                feas = (rho <= 1.0 + FEASIBILITY_TOLERANCE) & fin
                if objective != 'equal':
                    # uncertified just above one: one grasp's phase one decides (_single)
                    one_by_one[work[rest[~feas & fin & (rcodes < 0)
                                         & (rho < 1.0 + NEAR_ONE)]]] = True
                Nw[rest[feas]] = Nr[feas]
                st[rest[feas]] = _OPT
                # feasible after all: solve again from the feasible point (on the boundary
                # that point is the answer itself)
                again = np.nonzero(feas & (rho < 1.0 - FEASIBILITY_TOLERANCE))[0]
                if again.size and objective != 'equal':
                    sub4 = _socp.cones_subset(sub, again)
                    st4 = [Nr[again, i] for i in range(3)]
                    if objective == 'max':
                        st4.append(Nr[again].max(axis=-1))
                    x4, ok4, _, it, loose4 = _batch_main(sub4, objective, None, start=st4)
                    its[work[rest[again]]] += it
                    # the re-solve failed: the ratio's point is feasible, not least; those
                    # go one by one below
                    one_by_one[work[rest[again[~ok4 | loose4]]]] = True
                    Nw[rest[again[ok4]]] = np.stack(x4[:3], axis=-1)[ok4]
                # feasible but the least-bad point lies at an unbounded squeeze: one by one
                one_by_one[work[rest[(rho < 1.0 - FEASIBILITY_TOLERANCE) & ~fin]]] = True
                inf = ~feas
                mr = mu_d[rest]
                common = mr.max(axis=-1) == mr.min(axis=-1)
                Nb = Nr.copy()
                fb = fin.copy()
                rb_all = rho.copy()
                wb = np.stack([v[rest] for v in cones.w], axis=-1)
                other = np.nonzero(inf & ~common)[0]
                if other.size:
                    sub2 = _socp.cones_subset(sub, other)
                    rb, Nb2, fb2, it, rc2 = _batch_ratio(sub2, [mr[other, i] for i in range(3)],
                                                         objective)
                    its[work[rest[other]]] += it
                    Nb[other], fb[other], rb_all[other], rcodes[other] = Nb2, fb2, rb, rc2
                    wb[other] = mr[other]
                lt = np.nonzero(inf & fb)[0]
                if lt.size and objective != 'equal':
                    sub3 = _socp.cones_subset(sub, lt)
                    Nb[lt], it = _least_total_batch(sub3, [wb[lt, i] for i in range(3)],
                                                    rb_all[lt], Nb[lt], rcodes[lt])
                    its[work[rest[lt]]] += it
                Nw[rest[inf]] = np.where(fb[inf, None], Nb[inf], np.nan)
                bw[rest[inf]] = True
        N[work] = Nw * F0w[:, None]
        # best efforts within the limits exactly, as for one grasp (the iteration's point
        # is inside to its tolerance, ~1e-9 of the load's scale; a limit far below it had
        # been passed by 1e-6 of itself)
        wb = work[bw]
        N[wb] = np.clip(N[wb], lo[wb], hi[wb])
        status[work] = st
        best[work] = bw
    # one by one, as one grasp (rare): members feasible by the ratio whose least forces
    # the batch did not find, and members whose limit beyond CAP was treated as none and
    # is in the way after all (with the true limits, as _single's caller does)
    redo = {}
    if work.size:
        clamped = (hi[work] > _socp.CAP * F0w[:, None]) & np.isfinite(hi[work])
        one_by_one[work[clamped.any(axis=1) & ~_within(N[work], hi[work])]] = True
    if work.size and not settle:
        # (optimal_batch) what one grasp's path would settle is not settled here either:
        # a 'max' member whose second stage the batch did not settle had kept its first
        # stage's point as 'optimal', 4.6 % above the least total (the replay then
        # differed from the node)
        status[one_by_one] = _UNS
        N[one_by_one] = np.nan
    elif work.size:
        for j in np.nonzero(one_by_one)[0].tolist():
            member = type(grasp)(grasp.points.reshape(B, 3, 3)[j],
                                 grasp.normals.reshape(B, 3, 3)[j])
            ld = np.broadcast_to(load, shape + (6,)).reshape(B, 6)[j]
            r = _one(member, ld.tolist(), mu[j].tolist(), s, lo[j].tolist(), hi[j].tolist(),
                     objective, None)
            N[j], status[j], best[j] = r.normal_forces, _CODE[str(r.status)], r.best_effort
            its[j] += r.iterations
            redo[j] = r
    if work.size:
        def compute():
            out = required.copy()
            with np.errstate(all='ignore'):
                # from this load's own answer, as for one grasp (its fingers at the
                # worst ratio are the likely set); members without one start cold. The
                # weights 1 / c_i undo the division: max_i c_i |f_i / c_i| / N_i
                rho1 = _batch_ratio(cones, [1.0 / c[:, i] for i in range(3)], objective,
                                    start=Nw)[0]
            out[work] = np.where(rho1 > _ZERO_MU, rho1, 0.0)
            for j, r in redo.items():
                out[j] = r.required_mu
            return out.reshape(shape)
        required_out = _Lazy((compute,))
    else:
        required_out = required.reshape(shape)
    Tf = grasp.tangent_frames.reshape(B, 3, 2, 3)
    P = grasp.points.reshape(B, 3, 3)
    with np.errstate(all='ignore'):
        f = g + np.einsum('biaj,bj->bia', G, N)
        force = np.einsum('bia,biad->bid', f, Tf)
        W = np.concatenate([force, np.cross(P, force)], axis=-1)
        use = _use(np.sqrt(f[..., 0] * f[..., 0] + f[..., 1] * f[..., 1]), mu * N, N)
    bad = status == 0
    W[bad] = np.nan
    use[bad] = np.nan
    # no finite command (a best effort at an unbounded squeeze): no margins either
    use[np.isnan(N).any(axis=-1)] = np.nan
    warm_out = _Warm(shape, objective, (codes, xwarm), None)
    return GripResult(normal_forces=N.reshape(shape + (3,)),
                      friction_wrenches=W.reshape(shape + (3, 6)),
                      status=_STATUS[status].reshape(shape),
                      slip_margin=(1.0 - use).reshape(shape + (3,)),
                      friction_use=use.reshape(shape + (3,)),
                      best_effort=best.reshape(shape), iterations=its.reshape(shape),
                      objective=objective, warm_start=warm_out, _required=required_out)


def _batch_main(cones, objective, warm, start=None, defer=None):
    """
    Batch ``sum`` or lexicographic ``(max, sum)``: (x list, solved, codes, its, loose).

    ``loose``: solved members of ``max`` whose second stage (least total among the least
    largest) the batch did not settle; the caller solves them one by one, as one grasp
    (which has more ways to settle it: ``least_largest_edge``, a ladder of relaxations).
    ``defer`` (``sum`` only): members left unsolved where the fast paths fail (see
    :func:`._socp.solve_batch`).
    """
    mi = 40 if start is None else 80
    if objective == 'sum':
        x, solved, codes, its = _socp.solve_batch(cones, _socp.SUM, warm=warm, start=start,
                                                  max_iter=mi, defer=defer)
        # (a certified member holds; the check only where none is)
        idx = np.flatnonzero(solved & (codes < 0))
        if idx.size:
            solved[idx] = _cones_hold_batch(_socp.cones_subset(cones, idx), [v[idx] for v in x])
        return x, solved, codes, its, np.zeros(solved.shape, bool)
    if warm is not None:
        wc, wx = warm
        warm = (wc, wx[:4]) if len(wx) >= 4 else None
    x, solved, codes, its = _socp.solve_batch(cones, _socp.MAX, warm=warm, start=start,
                                              max_iter=mi)
    t = np.maximum(np.maximum(x[0], x[1]), x[2])
    hi2 = [np.minimum(h, np.where(solved, t, np.inf)) for h in cones.hi]
    c2 = _socp.Cones(cones.g, cones.G, cones.w, cones.lo, hi2)
    done2 = np.zeros(solved.shape, bool)
    # a strict minimum of stage 1 is its only minimiser, so stage 2's answer (as _solve_main)
    c2codes = np.full(codes.shape, -1, np.int64)
    for code in np.unique(codes[solved & (codes >= 0)]):
        idx = np.nonzero(solved & (codes == code))[0]
        done2[idx] = _socp.strict_batch(_socp.cones_subset(cones, idx), _socp.MAX, code,
                                        [v[idx] for v in x[:4]])
        # stage 2 from the stage-1 active sets (top rows become upper limits)
        p2 = _second_stage_pattern(_socp.decode(int(code)))
        if p2 is not None:
            c2codes[idx] = _socp.encode(p2)
    have = solved & ~done2 & (c2codes >= 0)
    if np.any(have):
        idx = np.nonzero(have)[0]
        sub = _socp.cones_subset(c2, idx)
        xs, ok, it = _socp.polish_batch(sub, _socp.SUM, c2codes[idx], [v[idx] for v in x[:3]])
        its[idx] += it
        sel = idx[ok]
        for j in range(3):
            x[j][sel] = xs[j][ok]
        done2[sel] = True
    # (a member whose first stage is uncertified goes one by one: one grasp has more ways
    # to settle it exactly, and batch and one grasp then agree; a review found totals 1e-6
    # apart on a near-symmetric grasp, where the batch had run stage 2 relaxed)
    again = np.nonzero(solved & ~done2 & (codes >= 0))[0]
    if again.size:
        # as for one grasp: stage 2 from scratch, the limit relaxed by a few ulps of t
        sub = _socp.cones_subset(cones, again)
        hi3 = [np.minimum(h, t[again] * (1.0 + 1e-12)) for h in sub.hi]
        c3 = _socp.Cones(sub.g, sub.G, sub.w, sub.lo, hi3)
        x3, ok3, cc3, it = _socp.solve_batch(c3, _socp.SUM)
        its[again] += it
        ok3 &= (cc3 >= 0) | _cones_hold_batch(sub, x3)
        for j in range(3):
            x[j][again[ok3]] = x3[j][ok3]
        done2[again[ok3]] = True
    x[3] = np.maximum(np.maximum(x[0], x[1]), x[2])
    solved &= _cones_hold_batch(cones, x[:3]) | (codes >= 0)
    # (the first stage's point was kept: its total could be 20 % above the least one)
    return x, solved, codes, its, solved & ~done2


def _cones_hold_batch(cones, x, tol=_CONE_TOL):
    f = cones.friction(x)
    scale = np.maximum(1.0, np.max(np.abs(np.stack(x[:3])), axis=0))
    ok = np.ones(np.shape(scale), bool)
    for i in range(3):
        ok &= np.hypot(*f[i]) - cones.w[i] * x[i] <= tol * scale
        ok &= (x[i] >= cones.lo[i] - tol * scale) & (x[i] <= cones.hi[i] + tol * scale)
    return ok


def _batch_ratio(cones, w, objective, start=None):
    """Batched min-max ratio with weights ``w``; ``start``: forces ``(B, 3)`` to begin from."""
    c = _socp.Cones(cones.g, cones.G, list(w), cones.lo, cones.hi)
    if objective == 'equal':
        rho, t = _socp.min_max_ratio_1d(c, _socp.BATCH)
        fin = np.isfinite(t)
        return (rho, np.stack([t, t, t], axis=-1), fin, np.zeros(np.shape(rho), int),
                np.full(np.shape(rho), -1, np.int64))
    ys = None
    if start is not None:
        with np.errstate(all='ignore'):
            tot = start.sum(axis=-1)
            ys = ([start[:, i] / tot for i in range(3)], 1.0 / tot)
    rho, N, fin, codes, its = _socp.min_max_ratio(c, _socp.BATCH, start=ys)
    return rho, np.stack(N, axis=-1), fin, its, codes


def _second_stage_pattern(pattern):
    """
    Map the active set of a ``'max'`` solve to a warm start of its least-total stage.

    ``N_i = t`` becomes ``N_i`` at its (new) upper limit; ``None`` when the result is not
    a pattern the Newton solver can start from (2 or 3 active rows).
    """
    p2 = []
    for el in pattern:
        if el[0] == _socp.TOP:
            if (_socp.UPPER, el[1]) not in p2:
                p2.append((_socp.UPPER, el[1]))
        else:
            p2.append(el)
    p2 = _socp._trim(tuple(p2), 3)
    return p2 if _socp.pattern_rows(p2) in (2, 3) else None
