"""
Theorem 1: the unique split of a wrench into three friction wrenches.

The paper's construction (eqs. 8-11): for contacts ``p_i`` with tangent planes ``Pi_i``
meeting in one point ``p`` not in the plane of the contacts,
``D = F_1 (+) F_2 (+) F_3`` and the projection onto ``F_i`` is

    P_i = Sigma_i (x) xi_i / [xi_i|Sigma_i] + S_i (x) eta_i / [eta_i|S_i]        (11)

with ``Sigma_i`` the line ``p_j p_k``, ``S_i`` the line ``Pi_j cap Pi_k``, ``xi_i`` the line
``p_i p`` and ``eta_i`` (eq. 8) the line of ``Pi_i`` through ``p_i`` in the contact plane.
Conventions are those of :mod:`grasp_friction_node.screws`.
"""

import enum
import math
import weakref

import numpy as np

from . import _kernel, grip as _grip
from .errors import GraspError, SingularGraspError
from .screws import cross, FORCE

_operator, _apply = _kernel.operator, _kernel.apply
_operator_into, _apply_into = _kernel.operator_into, _kernel.apply_into

#: Threshold on the singularity margin (and on the relative size of contact
#: separations and of the contact triangle): below it a grasp is singular or degenerate.
#: Results lose about ``eps / margin`` relative accuracy, so at most ~1e-10 here.
SINGULARITY_TOLERANCE = 1e-6

#: The RMS distance of the contacts from their centroid [m] must lie in this range: the
#: operator's denominator grows as its cube and leaves float64 beyond ~1e-100 and ~1e102 m
#: (a scale sweep: answers exact to 1e-15 from 1e-100 to 1e102, NaN or wrong outside).
SIZE_RANGE = (1e-90, 1e90)

#: Batches are processed in chunks of this many grasps, so temporaries stay in cache.
_CHUNK = 4096
#: The chunk of the one-shot :func:`decompose` (it keeps nothing; fewer numpy calls pay
#: more than the cache it loses: 15-16 ms against 16-19 ms per 100 000 at 4096).
_ONESHOT_CHUNK = 8192

_TOL2 = SINGULARITY_TOLERANCE * SINGULARITY_TOLERANCE
#: The fast certificate of :func:`_kernel.operator` passes only with this much to
#: spare (its bounds use other rounding than the exact checks); grasps that fail it
#: take the exact checks, so every decision is the exact one.
_KTOL2 = 16.0 * _TOL2
_K9TOL2 = 9.0 * _KTOL2
_SHAPE33 = (3, 3)
_SHAPE6 = (6,)
_F = np.dtype(float)
_UNIT_WRENCHES = tuple(tuple(float(i == c) for i in range(6)) for c in range(6))


class GraspStatus(enum.IntEnum):
    """Per-member status of a batched :class:`Grasp` (``Grasp.status``)."""

    #: Theorem 1 holds: the decomposition is unique.
    OK = 0
    #: A point or normal is NaN/inf, a normal has zero length, or the contacts' spread is
    #: outside :data:`SIZE_RANGE`.
    INVALID = 1
    #: Two contacts coincide or the three are collinear.
    DEGENERATE = 2
    #: Theorem 1's condition fails (margin below :data:`SINGULARITY_TOLERANCE`).
    SINGULAR = 3


def _as_array(value, name, tail):
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise GraspError(f'Expected `{name}` to be an array of numbers: {exc}') from None
    if arr.shape == tail:
        return arr
    if arr.shape[arr.ndim - len(tail):] != tail or arr.ndim < len(tail):
        want = ', '.join(['...'] + [str(t) for t in tail])
        raise GraspError(f'Expected `{name}` to have shape ({want}), got {arr.shape}.')
    return arr


def _check_finite_list(values, name, tail):
    if not all(map(math.isfinite, values)):
        bad = np.argwhere(~np.isfinite(np.reshape(values, tail)))[0]
        value = values[int(np.ravel_multi_index(bad, tail))]
        raise GraspError(f'`{name}` must be finite, got {value} at index '
                         f'{tuple(int(b) for b in bad)}.')


def _unit_normals_list(N):
    out = []
    for i in (0, 3, 6):
        x, y, z = N[i], N[i + 1], N[i + 2]
        s = x * x + y * y + z * z
        if not 1e-250 < s < 1e250:            # zero, or squares under/overflow: rescale
            a = max(abs(x), abs(y), abs(z))
            if a == 0.0:
                raise GraspError(f'`normals[{i // 3}]` has zero length; each normal must be '
                                 'non-zero.')
            x, y, z = x / a, y / a, z / a
            s = x * x + y * y + z * z
        s = s ** -0.5
        out += (x * s, y * s, z * s)
    return out


def _pow2_scale(P):
    """
    Return the exact power of two that brings the largest ``|coordinate|`` to [0.5, 1).

    ``P``: 9 floats (one, for any non-finite or zero input), or ``(9, m)`` components (one
    per member). The exact checks and the margin are scale-free but square lengths up to
    the eighth power: at 1e52 m or 1e-55 m they had overflowed or underflowed (a NaN
    margin, a regular grasp called singular). Scaled by a power of two, their numbers are
    the same to the last bit wherever nothing overflows.
    """
    # (at most 2**1000: subnormal points stay tiny, and SIZE_RANGE refuses them)
    if isinstance(P, list):
        top = max(abs(P[0]), abs(P[1]), abs(P[2]), abs(P[3]), abs(P[4]), abs(P[5]),
                  abs(P[6]), abs(P[7]), abs(P[8]))
        return (math.ldexp(1.0, min(1000, -math.frexp(top)[1])) if 0.0 < top < math.inf
                else 1.0)
    top = np.abs(P).max(axis=0)
    ok = (top > 0.0) & (top < math.inf)
    k = np.minimum(1000, -np.frexp(np.where(ok, top, 1.0))[1])
    return np.where(ok, np.ldexp(1.0, k), 1.0)


def _scaled_basis(P, N):
    """``(b, c)``: the basis of the points ``P`` times ``c = _pow2_scale(P)`` (lists or rows)."""
    c = _pow2_scale(P)
    if isinstance(P, list):
        return _kernel.basis(P if c == 1.0 else [v * c for v in P], N), c
    return _kernel.basis(P * c, N), c


def _unit_normals_array(n):
    """Normalise ``(9, m)`` normal components (rescaled first: no under/overflow)."""
    n = n.reshape(3, 3, -1)
    n = n / np.abs(n).max(axis=1)[:, None]
    n /= np.sqrt((n * n).sum(axis=1))[:, None]
    return n.reshape(9, -1)


def _batch_wrench(w, name, shape):
    """Check a batch's wrench array ``w``; return it as ``(B, 6)`` (maybe a broadcast view)."""
    try:
        w = np.broadcast_to(w, shape + (6,))
    except ValueError:
        raise GraspError(f'Expected `{name}` to have shape (6,) or {shape + (6,)}, '
                         f'got {w.shape}.') from None
    if not (math.isfinite(w.sum()) or np.isfinite(w).all()):    # the sum may overflow
        raise GraspError(f'`{name}` must be finite.')
    return w.reshape(-1, 6)


def _regular(rhs, nT2, Q, N2):
    """Whether the certificate of :func:`_kernel.operator` holds, for ``(B,)`` arrays."""
    return (_KTOL2 * rhs < 1.0) & (nT2 > _K9TOL2 * Q * Q) & (N2 > 1e-100) & (N2 < 1e100)


def _margin(terms):
    """Smallest normalised denominator; ``terms`` as from :func:`_kernel.margin_terms`."""
    return min(math.sqrt(n / d) if d > 0.0 else 0.0 for n, d in terms)


_OK = GraspStatus.OK

#: Blocks of freed batches, kept for the next batch of the same size: fresh memory
#: costs a page fault per 4 KiB (a third of the time of a 100 000-grasp batch).
_POOL = {}
_POOL_MAX = 4


def _block(shape):
    try:
        return _POOL[shape].pop()
    except (KeyError, IndexError):
        return np.empty(shape)


def _release(*arrays):
    for a in arrays:
        free = _POOL.setdefault(a.shape, [])
        if len(free) < _POOL_MAX and a.nbytes <= 1 << 28:
            free.append(a)


class Grasp:
    """
    A three-finger grasp: contacts, inward normals and the paper's screws.

    Parameters
    ----------
    points : array-like, shape (..., 3, 3)
        Contact points ``p_i`` [m], one row per finger, in one frame.
    normals : array-like, shape (..., 3, 3)
        Surface normals at the contacts, pointing **into** the object; any non-zero
        length (they are normalised).

    Raises
    ------
    GraspError
        Wrong shape, NaN/inf, a zero normal, coincident or collinear contacts
        (single grasp only).
    SingularGraspError
        Theorem 1's condition fails: the point ``p`` where the tangent planes meet lies
        in the plane of the contacts, or the planes do not meet in a single point
        (single grasp only; the message quotes the margin).

    Notes
    -----
    Leading axes are a batch, as in :class:`scipy.spatial.transform.Rotation`. A batch
    never raises for one bad member: :attr:`status` holds a :class:`GraspStatus` per
    member, :attr:`margin` is 0 for non-OK members, and every result for a non-OK member
    is NaN.

    The singularity margin (:attr:`margin`) is dimensionless, invariant under rigid
    motions and under a change of length unit, and zero exactly where Theorem 1's
    condition fails: the smallest of the six denominators of eq. (10) taken for unit
    screws, with lengths in units of the RMS contact radius ``L`` (see
    :func:`grasp_friction_node._kernel.margin_terms`). The grasp is singular when it is
    below :data:`SINGULARITY_TOLERANCE`.

    Examples
    --------
    The paper's Example 2: a unit cylinder held at 120 degrees, its weight along -z.

    >>> import numpy as np
    >>> a = np.radians([0, 120, 240])
    >>> p = np.stack([np.cos(a), np.sin(a), 0 * a], axis=1)
    >>> g = Grasp(p, -p)
    >>> g.decompose([0, 0, -10, 0, 0, 0])[:, 2].round(4)
    array([-3.3333, -3.3333, -3.3333])

    """

    __slots__ = ('_P', '_N', '_B', '_op', '_shape', '_status', '_margin', '_cache',
                 '__weakref__')

    def __init__(self, points, normals):
        try:
            pts, nrm = np.asarray(points, _F), np.asarray(normals, _F)
        except (TypeError, ValueError, OverflowError):
            pts = nrm = None
        self._cache = {}
        self._margin = None
        if pts is not None and pts.shape == _SHAPE33 and nrm.shape == _SHAPE33:
            # one grasp. P, N (normals as given) are kept; unit normals and the screws
            # come when needed.
            self._shape = ()
            self._status = _OK
            self._P = P = pts.ravel().tolist()
            self._N = N = nrm.ravel().tolist()
            try:
                op, rhs, nT2, Q, N2 = _operator(P, N)
            except ZeroDivisionError:
                op = None
            else:
                # normals far from unit length could under/overflow the certificate
                if not (_KTOL2 * rhs < 1.0 and nT2 > _K9TOL2 * Q * Q
                        and 1e-100 < N2 < 1e100):
                    op = None
            self._op = op if op is not None else self._init_single_exact(P, N)
            return
        pts = _as_array(points, 'points', _SHAPE33)
        nrm = _as_array(normals, 'normals', _SHAPE33)
        if pts.shape != nrm.shape:
            raise GraspError(f'Expected `points` and `normals` to have the same shape, got '
                             f'{pts.shape} and {nrm.shape}.')
        self._shape = pts.shape[:-2]
        self._init_batch(pts.reshape(-1, 9), nrm.reshape(-1, 9))

    # -- construction ------------------------------------------------------------------
    def _init_single_exact(self, P, N):
        """Check one grasp exactly (raises what is wrong); return its operator."""
        _check_finite_list(P, 'points', (3, 3))
        _check_finite_list(N, 'normals', (3, 3))
        N = _unit_normals_list(N)
        b, c = _scaled_basis(P, N)          # (the checks are scale-free; see _pow2_scale)
        _, _, L2, sigma, nT, l, mS, x, w, u, e, den_xi, den_eta = b
        tol2 = _TOL2
        sig2 = [s[0] * s[0] + s[1] * s[1] + s[2] * s[2] for s in sigma]
        if min(sig2) <= tol2 * L2:
            i = sig2.index(min(sig2))
            raise GraspError(f'`points[{(i + 1) % 3}]` and `points[{(i + 2) % 3}]` coincide '
                             f'(distance {math.sqrt(sig2[i]) / c:.3g}); the contacts must be '
                             'distinct.')
        nT2 = nT[0] * nT[0] + nT[1] * nT[1] + nT[2] * nT[2]
        if nT2 <= tol2 * max(sig2) ** 2:
            raise GraspError('`points` are collinear; the three contacts must span a plane.')
        size = math.sqrt(L2) / c
        if not SIZE_RANGE[0] <= size <= SIZE_RANGE[1]:
            raise GraspError(f'`points` are spread over {size:.3g} m (RMS distance from their '
                             f'centroid); supported: {SIZE_RANGE[0]:g} to {SIZE_RANGE[1]:g} m.')
        for i in range(3):
            ui, ei, li, mi = u[i], e[i], l[i], mS[i]
            u2 = ui[0] * ui[0] + ui[1] * ui[1] + ui[2] * ui[2]
            e2 = ei[0] * ei[0] + ei[1] * ei[1] + ei[2] * ei[2]
            s2 = (L2 * (li[0] * li[0] + li[1] * li[1] + li[2] * li[2])
                  + mi[0] * mi[0] + mi[1] * mi[1] + mi[2] * mi[2])
            if (den_xi[i] * den_xi[i] <= tol2 * nT2 * u2
                    or den_eta[i] * den_eta[i] <= tol2 * e2 * s2):
                self._singular(b)
        self._cache['unit'] = N
        if c == 1.0:
            self._cache['basis'] = b
        return _kernel.operator(P, N)[0]

    @staticmethod
    def _singular(b):
        margin = _margin(_kernel.margin_terms(b))
        tol2 = SINGULARITY_TOLERANCE * SINGULARITY_TOLERANCE
        x, w, L2 = b[7], b[8], b[2]
        if x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + w * w * L2 <= tol2 * L2:
            why = 'the tangent planes do not meet in a single point'
        else:
            why = 'the point p where the tangent planes meet lies in the plane of the contacts'
        raise SingularGraspError(f"Theorem 1's condition fails: {why} (singularity margin "
                                 f'{margin:.3g} < {SINGULARITY_TOLERANCE:g}).')

    def _init_batch(self, P, N):
        # Only the inputs are stored: copies (a Grasp must not change when the caller's
        # arrays do), made in the layout of the chunks, blocks of (9, C) components. The
        # operator is recomputed chunk by chunk when needed (cheaper than writing and
        # re-reading ~40 doubles per grasp through memory); status comes from the first
        # pass over the batch, margin when read.
        B = P.shape[0]
        C = max(1, min(B, _CHUNK))
        Pb, Nb = _block((-(-B // C), 9, C)), _block((-(-B // C), 9, C))
        weakref.finalize(self, _release, Pb, Nb)
        for k, lo in enumerate(range(0, B, C)):
            m = min(C, B - lo)
            np.copyto(Pb[k, :, :m], P[lo:lo + m].T)
            np.copyto(Nb[k, :, :m], N[lo:lo + m].T)
        self._P, self._N, self._B, self._op = Pb, Nb, B, None
        self._status = self._margin = None

    def _blocks(self):
        """Yield ``(lo, points, normals)``: ``(9, m)`` components of each chunk."""
        C = self._P.shape[2]
        for k, lo in enumerate(range(0, self._B, C)):
            m = min(C, self._B - lo)
            yield lo, self._P[k, :, :m], self._N[k, :, :m]

    def _flat(self, blocks):
        """Blocks of components -> ``(B, 9)`` (a copy)."""
        return np.array(blocks.transpose(0, 2, 1).reshape(-1, 9)[:self._B])

    def _batch_status(self):
        if self._status is None:
            for _ in self._chunks():
                pass
        return self._status

    def _batch_margin(self):
        if self._margin is None:
            margins = np.empty(self._B)
            for lo, p, n in self._blocks():
                with np.errstate(all='ignore'):
                    n = _unit_normals_array(n)
                    b, c = _scaled_basis(p, n)
                    st, margin = self._chunk_status(p, n, b, _TOL2, c)
                margins[lo:lo + p.shape[1]] = margin
            self._margin = margins
        return self._margin

    def _chunks(self):
        """
        Yield ``(slice, operator)`` over chunks of a batch.

        Members that fail the fast certificate get the exact checks (and, when regular,
        an operator built from unit normals); the first pass fills the status. The
        operator's rows are scratch, overwritten by the next chunk.
        """
        B = self._B
        first = self._status is None
        if first:
            status = np.zeros(B, dtype=np.int8)
            exact = []
        else:
            exact = self._cache['exact']
        S = _block((_kernel.OPERATOR_ROWS, self._P.shape[2]))
        for lo, p, n in self._blocks():
            m = p.shape[1]
            with np.errstate(all='ignore'):
                op, *checks = _operator_into(p, n, S[:, :m], first)
                if first:
                    idx = np.flatnonzero(~_regular(*checks))
                    if idx.size:
                        ps, nu = p[:, idx], _unit_normals_array(n[:, idx])
                        b, c = _scaled_basis(ps, nu)
                        st, _ = self._chunk_status(ps, nu, b, _TOL2, c)
                        status[lo + idx] = st
                        keep = st == GraspStatus.OK
                        idx, nu = idx[keep], nu[:, keep]
                        exact.append(lo + idx)
                else:
                    a, b = np.searchsorted(exact, [lo, lo + m])
                    idx = exact[a:b] - lo
                    nu = _unit_normals_array(n[:, idx]) if idx.size else None
                if idx.size:
                    # rebuilt from unit normals; the normals' rows are the stored input
                    sub = _operator(p[:, idx], nu)[0]
                    op = op[:9] + tuple(np.array(r) for r in op[9:12]) + op[12:]
                    for row, s in zip(op[9:], sub[9:]):
                        row[idx] = s
            yield slice(lo, lo + m), op
        _release(S)
        if first:
            self._cache['exact'] = np.concatenate(exact) if exact else np.empty(0, int)
            self._status = status

    @staticmethod
    def _chunk_status(p, n, b, tol2, scale=1.0):
        # (b is the basis of p times scale: see _scaled_basis)
        valid = np.isfinite(p).all(axis=0) & np.isfinite(n).all(axis=0)
        size = np.sqrt(b[2]) / scale
        sized = (size >= SIZE_RANGE[0]) & (size <= SIZE_RANGE[1])
        sig2 = [s[0] * s[0] + s[1] * s[1] + s[2] * s[2] for s in b[3]]
        nT2 = b[4][0] * b[4][0] + b[4][1] * b[4][1] + b[4][2] * b[4][2]
        smax = np.maximum(np.maximum(sig2[0], sig2[1]), sig2[2])
        degenerate = ((np.minimum(np.minimum(sig2[0], sig2[1]), sig2[2]) <= tol2 * b[2])
                      | (nT2 <= tol2 * smax * smax))
        ratio = None
        for num, den in _kernel.margin_terms(b):
            r = num / den
            ratio = r if ratio is None else np.fmin(ratio, r)
        st = np.full(p.shape[1], GraspStatus.OK, dtype=np.int8)
        st[~(ratio >= tol2)] = GraspStatus.SINGULAR
        st[~sized] = GraspStatus.INVALID
        st[degenerate] = GraspStatus.DEGENERATE
        st[~valid] = GraspStatus.INVALID
        return st, np.where(st == GraspStatus.OK, np.sqrt(ratio), 0.0)

    # -- basic attributes --------------------------------------------------------------
    @property
    def shape(self):
        """Batch shape: ``()`` for one grasp."""
        return self._shape

    @property
    def status(self):
        """:class:`GraspStatus` of the grasp, or an int8 array of codes for a batch."""
        if not self._shape:
            return self._status
        return self._batch_status().reshape(self._shape)

    @property
    def margin(self):
        """Dimensionless singularity margin, shape ``(...)``; 0 at a singular grasp."""
        if not self._shape:
            if self._margin is None:
                if _pow2_scale(self._P) == 1.0:
                    b = self._full_basis()
                else:
                    b = _scaled_basis(self._P, self._components()[1])[0]
                self._margin = _margin(_kernel.margin_terms(b))
            return self._margin
        return self._batch_margin().reshape(self._shape)

    def _arr(self, flat, tail):
        """Component list/array ``(k, B)`` -> ``(..., *tail)``."""
        if not self._shape:
            return np.array(flat, dtype=float).reshape(tail)
        return np.asarray(flat).T.reshape(self._shape + tail)

    @property
    def points(self):
        """Contact points ``p_i`` [m], shape ``(..., 3, 3)``; NaN for non-OK members."""
        return self._arr(self._components()[0], (3, 3))

    @property
    def normals(self):
        """Return the unit inward normals ``n_i``, shape ``(..., 3, 3)``."""
        return self._arr(self._components()[1], (3, 3))

    # -- the decomposition -------------------------------------------------------------
    def _wrench(self, wrench, name):
        w = _as_array(wrench, name, _SHAPE6)
        if not self._shape:
            if w.ndim != 1:
                raise GraspError(f'Expected `{name}` to have shape (6,) for one grasp, '
                                 f'got {w.shape}.')
            wl = w.tolist()
            if not math.isfinite(sum(wl)):                # rare: find the culprit
                _check_finite_list(wl, name, (6,))
            return wl
        return _batch_wrench(w, name, self._shape)

    def _apply(self, *Ws):
        """
        ``P_i(W)``, shape ``(..., 3, 6)``, for each ``W`` as returned by :meth:`_wrench`.

        Returns one array for one wrench, else a list; a batch computes its screws once
        per chunk for all of them.
        """
        if not self._shape:
            op = self._op
            outs = [np.fromiter(_apply(op, W), _F).reshape(3, 6) for W in Ws]
            return outs[0] if len(Ws) == 1 else outs
        B = self._B
        C = self._P.shape[2]
        outs = [np.empty((B, 18)) for _ in Ws]
        buf, T, wbuf = _block((18, C)), _block((_kernel.APPLY_ROWS, C)), _block((6, C))
        for sl, op in self._chunks():
            m = sl.stop - sl.start
            dst, t, w = buf[:, :m], T[:, :m], wbuf[:, :m]
            for W, out in zip(Ws, outs):
                np.copyto(w, W[sl].T)
                with np.errstate(all='ignore'):          # bad members are NaN, masked below
                    _apply_into(op, w, dst, t)
                out[sl] = dst.T
        _release(buf, T, wbuf)
        bad = self._batch_status() != GraspStatus.OK
        for out in outs:
            out[bad] = np.nan
        outs = [out.reshape(self._shape + (3, 6)) for out in outs]
        return outs[0] if len(Ws) == 1 else outs

    def decompose(self, wrench):
        """
        Split ``wrench`` into its three friction parts ``P_i(wrench)`` (eq. 11).

        Parameters
        ----------
        wrench : array-like, shape (6,) or (..., 6)
            ``(f; m)`` [N, N·m], moment about the frame origin; broadcast over the batch.

        Returns
        -------
        parts : ndarray, shape (..., 3, 6)
            ``F_i in F_i`` (zero moment about ``p_i``, force orthogonal to ``n_i``) with
            ``parts.sum(axis=-2) == wrench``. NaN rows for non-OK batch members.

        Raises
        ------
        GraspError
            ``wrench`` has the wrong shape or is not finite.

        """
        op = self._op
        if op is not None:                          # one grasp, the common case inline
            try:
                w = np.asarray(wrench, _F)
            except (TypeError, ValueError, OverflowError):
                w = None
            if w is not None and w.shape == _SHAPE6:
                W = w.tolist()
                if math.isfinite(sum(W)):
                    return np.fromiter(_apply(op, W), _F).reshape(3, 6)
            return np.fromiter(_apply(op, self._wrench(wrench, 'wrench')), _F).reshape(3, 6)
        return self._apply(self._wrench(wrench, 'wrench'))

    def _loaded(self, load, normal_forces):
        """``load + sum_j N_j nu_j`` in the component layout of :meth:`_apply`."""
        W = self._wrench(load, 'load')
        Nf = _as_array(normal_forces, 'normal_forces', (3,))
        if not self._shape:
            if Nf.ndim != 1:
                raise GraspError(f'Expected `normal_forces` to have shape (3,) for one '
                                 f'grasp, got {Nf.shape}.')
            nl = Nf.tolist()
            _check_finite_list(nl, 'normal_forces', (3,))
            nu = self._nu_list()
            return [W[a] + nl[0] * nu[a] + nl[1] * nu[6 + a] + nl[2] * nu[12 + a]
                    for a in range(6)]
        try:
            Nf = np.broadcast_to(Nf, self._shape + (3,)).reshape(-1, 3)
        except ValueError:
            raise GraspError(f'Expected `normal_forces` to have shape (3,) or '
                             f'{self._shape + (3,)}, got {Nf.shape}.') from None
        if not np.isfinite(Nf).all():
            raise GraspError('`normal_forces` must be finite.')
        nu = self.nu.reshape(-1, 3, 6)
        return W + np.einsum('bij,bi->bj', nu, Nf)

    def friction_wrenches(self, load, normal_forces):
        """
        Friction wrenches the fingers must exert to hold ``load`` (eq. 2).

        Parameters
        ----------
        load : array-like, shape (6,) or (..., 6)
            External wrench ``Phi`` on the object [N, N·m], moment about the origin.
        normal_forces : array-like, shape (3,) or (..., 3)
            Normal force magnitudes ``N_i`` [N] (positive pushes into the object).

        Returns
        -------
        F : ndarray, shape (..., 3, 6)
            ``F_i = -P_i(load + sum_j N_j nu_j)``, so that
            ``load + sum_i N_i nu_i + sum_i F_i = 0``.

        """
        return -self._apply(self._loaded(load, normal_forces))

    def _tangent_affine(self):
        """
        One grasp: ``friction_affine`` as flat lists of floats, cached (the solvers' data).

        Returns ``(A, G, T, P)``: ``g_ia = sum_c A[6 (2 i + a) + c] load_c``, ``G_iaj`` at
        ``6 i + 3 a + j``, the tangent frames ``T`` (``t_ia`` at ``6 i + 3 a``) and the
        points ``P`` (9 each). Built in Python floats from the operator (nine applications
        of eq. 11), so the first call on a new grasp costs little more than a solve.

        """
        data = self._cache.get('tangent_affine')
        if data is None:
            # tangent_frames in floats: t1_i = u_i oriented from p to p_i, t2_i = n_i x t1_i
            b = self._full_basis()
            P, N = self._components()
            sign = -1.0 if b[8] >= 0 else 1.0
            T = []
            for i in range(3):
                ux, uy, uz = b[9][i]
                r = sign / math.sqrt(ux * ux + uy * uy + uz * uz)
                ux, uy, uz = ux * r, uy * r, uz * r
                nx, ny, nz = N[3 * i:3 * i + 3]
                T += (ux, uy, uz, ny * uz - nz * uy, nz * ux - nx * uz, nx * uy - ny * ux)
            op = self._op
            # P(e_c) for the unit wrenches, then -t_ia . force_i
            cols = [_apply(op, e) for e in _UNIT_WRENCHES]
            nu = self._nu_list()
            cols_nu = [_apply(op, nu[6 * j:6 * j + 6]) for j in range(3)]
            A, G = [], []
            for i in range(3):
                for a in range(2):
                    t0, t1, t2 = T[6 * i + 3 * a:6 * i + 3 * a + 3]
                    b = 6 * i
                    A += [-(t0 * c[b] + t1 * c[b + 1] + t2 * c[b + 2]) for c in cols]
                    G += [-(t0 * c[b] + t1 * c[b + 1] + t2 * c[b + 2]) for c in cols_nu]
            data = self._cache['tangent_affine'] = (A, G, T, list(P))
        return data

    def _nu_list(self):
        nu = self._cache.get('nu_list')
        if nu is None:
            P, N = self._components()
            nu = []
            for i in range(3):
                px, py, pz = P[3 * i:3 * i + 3]
                nx, ny, nz = N[3 * i:3 * i + 3]
                nu += (nx, ny, nz, py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx)
            self._cache['nu_list'] = nu
        return nu

    # -- the paper's screws, for inspection ---------------------------------------------
    def _full_basis(self):
        b = self._cache.get('basis')
        if b is None:
            with np.errstate(all='ignore'):
                b = _kernel.basis(*self._components())
            self._cache['basis'] = b
        return b

    def _components(self):
        """Points and unit normals as 9 components each (floats, or ``(B,)`` arrays)."""
        if not self._shape:
            N = self._cache.get('unit')
            if N is None:
                N = self._cache['unit'] = _unit_normals_list(self._N)
            return self._P, N
        cached = self._cache.get('components')
        if cached is not None:
            return cached
        bad = self._batch_status() != GraspStatus.OK
        with np.errstate(all='ignore'):
            n = self._flat(self._N).reshape(-1, 3, 3)
            n /= np.abs(n).max(axis=-1, keepdims=True)         # tiny normals: rescale first
            n /= np.sqrt((n * n).sum(axis=-1, keepdims=True))
        p, n = self._flat(self._P), n.reshape(-1, 9)
        p[bad] = np.nan
        n[bad] = np.nan
        self._cache['components'] = p.T, n.T
        return p.T, n.T

    def _vec(self, v):
        """Vector of components -> ``(..., 3)``."""
        return self._arr(list(v), (3,))

    def _fingers(self, vs):
        """Per-finger vectors -> ``(..., 3, 3)``."""
        return np.stack([self._vec(v) for v in vs], axis=-2)

    @property
    def nu(self):
        """Return the normal lines ``nu_i = (n_i; p_i x n_i)`` (eq. 1), shape ``(..., 3, 6)``."""
        n = self.normals
        return np.concatenate([n, cross(self.points, n)], axis=-1)

    @property
    def Sigma(self):
        """Return the unit lines ``Sigma_i`` through ``p_j`` and ``p_k``, shape ``(..., 3, 6)``."""
        b = self._full_basis()
        s = self._fingers(b[3])
        s = s / np.linalg.norm(s, axis=-1, keepdims=True)
        p = self.points[..., [1, 2, 0], :]
        return np.concatenate([s, cross(p, s)], axis=-1)

    @property
    def S(self):
        """
        Return ``S_i``, the line ``Pi_j cap Pi_k``, shape ``(..., 3, 6)``.

        Unit direction, moment about the frame origin; ``Omega nu_j`` (a unit couple)
        when ``Pi_j`` and ``Pi_k`` are parallel.
        """
        b = self._full_basis()
        c = self._vec(b[0])[..., None, :]
        ll = self._fingers(b[5])
        m = self._fingers(b[6]) + cross(c, ll)
        nl = np.linalg.norm(ll, axis=-1, keepdims=True)
        scale = np.where(nl > 1e-12, nl, np.linalg.norm(m, axis=-1, keepdims=True))
        return np.concatenate([ll, m], axis=-1) / scale

    @property
    def xi(self):
        """
        ``xi_i in Z_i`` with ``omega = u_i``, shape ``(..., 3, 6)``.

        ``u_i`` is the unit vector along the line ``p p_i``, from ``p`` towards ``p_i``
        (towards ``-d`` when ``p`` is the direction ``d`` at infinity).
        """
        b = self._full_basis()
        # u_i = x - w q_i is (p - p_i) w: orient it from p to p_i as the paper does
        sign = np.where(self._arr([b[8]], ()) >= 0, -1.0, 1.0)[..., None, None]
        u = self._fingers(b[9]) * sign
        u = u / np.linalg.norm(u, axis=-1, keepdims=True)
        return np.concatenate([u, cross(self.points, u)], axis=-1)

    @property
    def eta(self):
        """``eta_i`` of eq. (8), built from the unit :attr:`Sigma`, shape ``(..., 3, 6)``."""
        sig = self.Sigma
        n = self.normals
        a = np.einsum('...id,...id->...i', n, sig[..., FORCE][..., [2, 0, 1], :])   # n_i.s_k
        b = np.einsum('...id,...id->...i', n, sig[..., FORCE][..., [1, 2, 0], :])   # n_i.s_j
        return a[..., None] * sig[..., [1, 2, 0], :] - b[..., None] * sig[..., [2, 0, 1], :]

    @property
    def p(self):
        """
        Point where the tangent planes meet, homogeneous ``(..., 4)``.

        ``(x, y, z, 1)`` for a finite point, ``(dx, dy, dz, 0)`` with a unit direction
        when the planes meet at infinity (parallel planes, or normals parallel to one
        plane).
        """
        b = self._full_basis()
        x = self._vec(b[7])
        w = self._arr([b[8]], ())
        c = self._vec(b[0])
        L = np.sqrt(self._arr([b[2]], ()))
        nx = np.linalg.norm(x, axis=-1)
        finite = np.abs(w) * L > SINGULARITY_TOLERANCE * nx
        with np.errstate(all='ignore'):
            pt = np.where(finite[..., None], x / w[..., None] + c, x / nx[..., None])
        return np.concatenate([pt, finite[..., None].astype(float)], axis=-1)

    @property
    def tangent_frames(self):
        """
        Orthonormal tangent frames ``(t1_i, t2_i)``, shape ``(..., 3, 2, 3)``.

        ``t1_i`` is the unit ``u_i`` (along ``p_i p``, in the tangent plane), and
        ``t2_i = n_i x t1_i``.
        """
        t = self._cache.get('frames')
        if t is None:
            t1 = self.xi[..., FORCE]
            t = np.stack([t1, cross(self.normals, t1)], axis=-2)
            t.setflags(write=False)         # cached: a caller's edit must not reach it
            self._cache['frames'] = t
        return t

    def friction_affine(self, load):
        """
        Express the friction forces as affine functions of the normal forces.

        Parameters
        ----------
        load : array-like, shape (6,) or (..., 6)
            External wrench on the object [N, N·m].

        Returns
        -------
        g : ndarray, shape (..., 3, 2)
        G : ndarray, shape (..., 3, 2, 3)
            The force finger ``i`` must exert tangentially, in :attr:`tangent_frames`, is
            ``f_i(N) = g_i + G_i @ N`` [N].

        """
        T = self.tangent_frames
        G = self._cache.get('G')
        W = self._wrench(load, 'load')
        if G is None:
            # column j: -P_i(nu_j), projected on the tangent frame of finger i
            nu = self.nu
            if self._shape:       # (B, 6); NaN rows of bad members are masked
                nus = [nu[..., j, :].reshape(-1, 6) for j in range(3)]
            else:
                nus = [nu[j].tolist() for j in range(3)]
            *cols, f = self._apply(*nus, W)
            G = -(T @ np.stack(cols, -1)[..., FORCE, :])      # (.., 3, 2, 3) @ (.., 3, 3, 3)
            G.setflags(write=False)
            self._cache['G'] = G
        else:
            f = self._apply(W)
        g = -(T @ f[..., FORCE, None])[..., 0]
        return g, G

    def min_normal_forces(self, load, mu, *, safety_factor=1.0, min_force=0.0,
                          max_force=math.inf, objective='sum', warm_start=None):
        """
        Smallest normal forces that hold ``load`` without slipping.

        See :func:`grasp_friction_node.grip.min_normal_forces` for the problem, the
        parameters and the returned :class:`~grasp_friction_node.grip.GripResult`.
        """
        return _grip._solve(self, load, mu, safety_factor, min_force, max_force, objective,
                            warm_start)

    def __repr__(self):
        """Short description: batch shape, or the margin of one grasp."""
        if not self._shape:
            return f'Grasp(margin={self.margin:.3g})'
        return f'Grasp(shape={self._shape}, ok={int((self.status == 0).sum())})'


# The public one-shot function is the kernel's fused one itself (a wrapper would cost a
# thirtieth of its time), documented here.
decompose = _kernel.decompose
decompose.__module__, decompose.__qualname__ = __name__, 'decompose'
decompose.__doc__ = """
    Split ``wrench`` into its three friction parts on a new grasp, in one call.

    The same as ``Grasp(points, normals).decompose(wrench)`` (the same answers, to rounding
    for one grasp; the same errors), faster where no :class:`Grasp` is kept: one grasp
    runs the construction and eq. (11) fused in one Python frame; a batch runs chunk by
    chunk without storing its screws. Keep a :class:`Grasp` to decompose several wrenches
    on the same contacts, or to read its screws, margin or per-member status.

    Parameters
    ----------
    points : array-like, shape (3, 3) or (..., 3, 3)
        Contact points ``p_i`` [m], one row per finger.
    normals : array-like, same shape
        Inward surface normals ``n_i`` (any non-zero length).
    wrench : array-like, shape (6,) or (..., 6)
        ``(f; m)`` [N, N·m], moment about the frame origin; broadcast over the batch.

    Returns
    -------
    parts : ndarray, shape (..., 3, 6)
        ``F_i``, summing to ``wrench``; NaN rows for batch members whose grasp is not OK.

    Raises
    ------
    GraspError, SingularGraspError
        As :class:`Grasp` and :meth:`Grasp.decompose` (a single grasp only, for the grasp
        itself).

    Examples
    --------
    >>> import numpy as np
    >>> a = np.radians([0, 120, 240])
    >>> p = np.stack([np.cos(a), np.sin(a), 0 * a], axis=1)
    >>> decompose(p, -p, [0, 0, -10, 0, 0, 0])[:, 2].round(6)
    array([-3.333333, -3.333333, -3.333333])

"""
__test__ = {'decompose': decompose}     # (doctest skips functions defined elsewhere)


def _general(points, normals, wrench):
    """:func:`decompose` for anything but one plain regular grasp (see :mod:`._kernel`)."""
    pts = _as_array(points, 'points', _SHAPE33)
    nrm = _as_array(normals, 'normals', _SHAPE33)
    if pts.ndim == 2 or pts.shape != nrm.shape:
        return Grasp(pts, nrm).decompose(wrench)    # one grasp, or the error it raises
    shape = pts.shape[:-2]
    w = _as_array(wrench, 'wrench', _SHAPE6)
    W = _batch_wrench(w, 'wrench', shape)
    P, N = pts.reshape(-1, 9), nrm.reshape(-1, 9)
    B = P.shape[0]
    C = max(1, min(B, _ONESHOT_CHUNK))
    out = np.empty((B, 18))
    S, T = _block((_kernel.OPERATOR_ROWS, C)), _block((_kernel.APPLY_ROWS, C))
    buf, pn = _block((18, C)), _block((24, C))
    slow = []
    with np.errstate(all='ignore'):
        for lo in range(0, B, C):
            m = min(C, B - lo)
            p, n, wc = pn[0:9, :m], pn[9:18, :m], pn[18:24, :m]
            np.copyto(p, P[lo:lo + m].T)
            np.copyto(n, N[lo:lo + m].T)
            np.copyto(wc, W[lo:lo + m].T)
            op, *checks = _operator_into(p, n, S[:, :m], True)
            idx = np.flatnonzero(~_regular(*checks))
            if idx.size:
                slow.append(lo + idx)
            _apply_into(op, wc, buf[:, :m], T[:, :m])
            out[lo:lo + m] = buf[:, :m].T
    _release(S, T, buf, pn)
    if slow:
        # members the fast certificate cannot pass: the exact checks (NaN if not OK)
        idx = np.concatenate(slow)
        out[idx] = Grasp(P[idx].reshape(-1, 3, 3), N[idx].reshape(-1, 3, 3)).decompose(
            W[idx]).reshape(-1, 18)
    return out.reshape(shape + (3, 6))


_kernel.general = _general
_kernel._KTOL2, _kernel._K9TOL2 = _KTOL2, _K9TOL2
