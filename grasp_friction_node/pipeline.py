"""
The node's logic without ROS: settings, pairing, basis reuse, warm start, counters.

The rclpy node (``node.py``) and the offline bag replay (``replay.py``) both
feed messages to one :class:`Pipeline`, so they follow the same rules and
produce the same numbers. The rules, in the order they are applied to every
incoming message (contacts or external wrench):

1. **Parse.** The message is converted (:mod:`grasp_friction_node.messages`)
   and *replaces* the latest message of its kind, good or bad: a message
   that cannot be used (NaN, wrong count, malformed cloud, zero normal,
   coincident or collinear contacts, singular grasp) leaves that kind
   *unusable* until the next good one, so no output is ever computed from
   contacts older than the newest ones received. Contacts are built into a
   :class:`~grasp_friction_node.Grasp` here, once per distinct geometry.
2. **Own error.** An unusable message is counted ``invalid`` (or
   ``singular`` for a singular grasp) and answered with nothing.
3. **Waiting.** Until both kinds have been received the message is counted
   ``waiting``.
4. **Other error.** If the latest message of the other kind is unusable the
   message is counted under that kind's error.
5. **Frame.** The wrench's ``frame_id`` must equal the contacts' (it is
   never transformed or silently used): else ``frame_mismatch``.
6. **Stamps.** :func:`pair_decision`: the two stamps may differ by at most
   ``stamp_tolerance``; contacts stamped zero are *static* and pair with any
   wrench. Else ``stale``.
7. **Solve.** ``Grasp.min_normal_forces`` with the current settings. While
   the contacts are unchanged (bit-equal points and normals, same frame)
   the grasp's basis is reused and the solver is warm-started from the
   previous solve. A settings change rebuilds the grasp and drops the warm
   start, so it takes effect on the next solve.
8. **Infeasible.** Counted ``infeasible``; ``on_infeasible`` decides what is
   published: ``best_effort`` (the solver's best-effort forces),
   ``max_force`` (every finger at ``max_normal_force``) or ``none``.
9. **Never NaN.** A result with a non-finite value is counted ``error`` and
   not published.

Every message ends in exactly one outcome (:data:`OUTCOMES`), and the counter
of that outcome goes up by one, so ``received == sum of outcomes`` always.
Answered outputs carry the newer of the two stamps and the contacts' frame.
"""

from dataclasses import dataclass, field, fields, replace
import math
import reprlib
import time

import numpy as np

from .decomposition import Grasp
from .errors import GraspError, SingularGraspError
from .grip import MU_MIN
from .messages import contacts_from_point_cloud2, contacts_from_pose_array
from .messages import MessageError, wrench_from_msg

# Outcomes of one incoming message (exactly one each).
ANSWERED = 'answered'
WAITING = 'waiting'
INVALID = 'invalid'
STALE = 'stale'
FRAME_MISMATCH = 'frame_mismatch'
SINGULAR = 'singular'
INFEASIBLE = 'infeasible'
ERROR = 'error'
#: Every outcome; :class:`Counters` has one counter per name.
OUTCOMES = (ANSWERED, WAITING, INVALID, STALE, FRAME_MISMATCH, SINGULAR, INFEASIBLE, ERROR)

#: Which message triggered a solve.
CONTACTS = 'contacts'
EXTERNAL_WRENCH = 'external_wrench'

#: Diagnostic levels, as diagnostic_msgs/DiagnosticStatus (OK, WARN, ERROR).
OK, WARN, ERROR_LEVEL = 0, 1, 2

try:  # The objectives the solver offers, if it lists them.
    from .grip import OBJECTIVES as _OBJECTIVES
except ImportError:  # pragma: no cover - older grip.py
    _OBJECTIVES = ('sum',)
OBJECTIVES = tuple(_OBJECTIVES)

CONTACTS_TYPES = ('pose_array', 'point_cloud2')
ON_INFEASIBLE = ('best_effort', 'max_force', 'none')
QOS_CHOICES = ('reliable', 'sensor_data')


@dataclass(frozen=True)
class ParamSpec:
    """
    One node parameter: its name, default, unit, limits and meaning.

    ``kind`` is the ROS parameter type (``double``, ``double_array``,
    ``integer``, ``bool``, ``string``, ``string_array``); ``low``/``high``
    bound numbers (inclusive unless ``low_open``), ``choices`` strings.
    ``read_only`` parameters are fixed at start-up (they decide topics or QoS).
    """

    name: str
    default: object
    kind: str
    unit: str
    description: str
    low: float = None
    high: float = None
    low_open: bool = False
    choices: tuple = ()
    read_only: bool = False


#: Every node parameter, in the order of ``config/params.yaml``.
PARAMETERS = (
    ParamSpec('friction_coefficient', (0.5,), 'double_array', '1',
              'Static friction coefficient mu: one value for every finger or three, '
              'in contact order.', low=0.0, high=10.0, low_open=True),
    ParamSpec('safety_factor', 1.0, 'double', '1',
              'Friction is planned for mu / safety_factor.', low=1.0, high=100.0),
    ParamSpec('min_normal_force', 0.0, 'double', 'N',
              'Lower bound on every normal force.', low=0.0, high=1e6),
    ParamSpec('max_normal_force', 100.0, 'double', 'N',
              'Upper bound on every normal force (> min_normal_force).',
              low=0.0, high=1e6, low_open=True),
    ParamSpec('objective', 'sum', 'string', '',
              'What the solver minimises over the normal forces.', choices=OBJECTIVES),
    ParamSpec('contacts_type', 'pose_array', 'string', '',
              "Message type on 'contacts': geometry_msgs/PoseArray or "
              'sensor_msgs/PointCloud2.', choices=CONTACTS_TYPES, read_only=True),
    ParamSpec('normals_point_into_object', True, 'bool', '',
              'True if the contact normals point into the object; false flips them.'),
    ParamSpec('stamp_tolerance', 0.05, 'double', 's',
              'Largest stamp difference between the paired contacts and wrench. '
              'Contacts stamped 0 are static and pair with any wrench.',
              low=0.0, high=3600.0),
    ParamSpec('on_infeasible', 'best_effort', 'string', '',
              "Published when no forces satisfy every cone: 'best_effort' (solver's "
              "best effort), 'max_force' (all fingers at max_normal_force) or 'none'.",
              choices=ON_INFEASIBLE),
    ParamSpec('qos', 'reliable', 'string', '',
              "Input QoS: 'reliable' (KEEP_LAST qos_depth) or 'sensor_data' "
              '(best effort, depth 5). Outputs are always reliable.',
              choices=QOS_CHOICES, read_only=True),
    ParamSpec('qos_depth', 100, 'integer', 'messages',
              "History depth of the 'reliable' QoS and of the outputs.",
              low=1, high=1000, read_only=True),
    ParamSpec('publish_markers', True, 'bool', '',
              "Publish the friction cones and force arrows on 'markers'."),
    ParamSpec('markers_rate', 10.0, 'double', 'Hz',
              'Most marker arrays published per second (the latest solve is drawn).',
              low=0.0, high=1000.0, low_open=True),
    ParamSpec('marker_force_scale', 0.01, 'double', 'm/N',
              'Length of a force arrow / height of a cone per newton.',
              low=0.0, high=10.0, low_open=True),
    ParamSpec('diagnostics_rate', 1.0, 'double', 'Hz',
              "Rate of the status published on '/diagnostics'.", low=0.1, high=100.0),
    ParamSpec('joint_names', ('finger_1', 'finger_2', 'finger_3'), 'string_array', '',
              "Three names, in contact order, labelling the layout of 'normal_forces' "
              "(the joints of the effort controller's 'joints' parameter).", ),
)
PARAMETER_SPECS = {spec.name: spec for spec in PARAMETERS}


def _check_number(spec, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f'{spec.name} must be a number, got {reprlib.repr(value)}'
    try:
        finite = math.isfinite(value)
    except OverflowError:                   # an int beyond float64
        finite = False
    if not finite:
        return f'{spec.name} must be finite, got {reprlib.repr(value)}'
    if spec.low is not None:
        if spec.low_open and not value > spec.low:
            return f'{spec.name} must be > {spec.low:g}, got {value!r}'
        if not spec.low_open and not value >= spec.low:
            return f'{spec.name} must be >= {spec.low:g}, got {value!r}'
    if spec.high is not None and not value <= spec.high:
        return f'{spec.name} must be <= {spec.high:g}, got {value!r}'
    return ''


def check_parameter(name, value):
    """
    Return why ``value`` is not acceptable for parameter ``name`` ('' if it is).

    Checks one value on its own (type, range, choices, length); relations
    between parameters are checked by :meth:`Settings.validate`.
    """
    spec = PARAMETER_SPECS.get(name)
    if spec is None:
        return f'unknown parameter {name!r}'
    if spec.kind in ('double', 'integer'):
        if spec.kind == 'integer' and (isinstance(value, bool) or not isinstance(value, int)):
            return f'{name} must be an integer, got {value!r}'
        return _check_number(spec, value)
    if spec.kind == 'double_array':
        if not isinstance(value, (int, float, list, tuple)) or isinstance(value, bool):
            return f'{name} must be a number or a list of 1 or 3 numbers, got {value!r}'
        values = list(value) if isinstance(value, (list, tuple)) else [value]
        if len(values) not in (1, 3):
            return f'{name} must have 1 or 3 values, got {len(values)}'
        for v in values:
            reason = _check_number(spec, v)
            if reason:
                return reason
        return ''
    if spec.kind == 'bool':
        return '' if isinstance(value, bool) else f'{name} must be true or false'
    if spec.kind == 'string':
        if not isinstance(value, str):
            return f'{name} must be a string, got {value!r}'
        if spec.choices and value not in spec.choices:
            return f'{name} must be one of {list(spec.choices)}, got {value!r}'
        return ''
    if not isinstance(value, (list, tuple)):    # string_array: joint_names
        return f'{name} must be a list of 3 names, got {value!r}'
    values = list(value)
    if len(values) != 3:
        return f'{name} must have 3 names, got {len(values)}'
    if any(not isinstance(v, str) or not v.strip() or ',' in v for v in values):
        return f'{name} must be non-empty strings without commas, got {values!r}'
    if len(set(values)) != 3:
        return f'{name} must be distinct, got {values!r}'
    return ''


@dataclass(frozen=True)
class Settings:
    """
    Every node parameter (see :data:`PARAMETERS` for units and meaning).

    Build with :meth:`from_mapping` (ROS parameter names and values), check
    with :meth:`validate`. Instances are immutable; change with
    :meth:`with_changes`.
    """

    friction_coefficient: tuple = (0.5,)
    safety_factor: float = 1.0
    min_normal_force: float = 0.0
    max_normal_force: float = 100.0
    objective: str = 'sum'
    contacts_type: str = 'pose_array'
    normals_point_into_object: bool = True
    stamp_tolerance: float = 0.05
    on_infeasible: str = 'best_effort'
    qos: str = 'reliable'
    qos_depth: int = 100
    publish_markers: bool = True
    markers_rate: float = 10.0
    marker_force_scale: float = 0.01
    diagnostics_rate: float = 1.0
    joint_names: tuple = ('finger_1', 'finger_2', 'finger_3')

    @classmethod
    def from_mapping(cls, values):
        """
        Return settings from ``{parameter name: value}``; missing names keep defaults.

        Raises
        ------
        ValueError
            For an unknown name or a bad set (the message is the reason).

        """
        settings = cls().with_changes(values)
        reason = settings.validate()
        if reason:
            raise ValueError(reason)
        return settings

    def with_changes(self, values):
        """
        Return a copy with ``{parameter name: value}`` applied (not validated).

        Raises
        ------
        ValueError
            For a name that is not a parameter.

        """
        changes = {}
        for name, value in dict(values).items():
            if name not in PARAMETER_SPECS:
                raise ValueError(f'unknown parameter {name!r}')
            kind = PARAMETER_SPECS[name].kind
            # (lists as tuples; anything else as it is, for validate() to name)
            if kind == 'double_array' and isinstance(value, (int, float)):
                value = (value,)
            elif (kind in ('double_array', 'string_array') and hasattr(value, '__iter__')
                  and not isinstance(value, (str, bytes, dict))):
                value = tuple(value)        # (rclpy gives array.array for double arrays)
            changes[name] = value
        return replace(self, **changes)

    def validate(self):
        """Return why this set of settings is unacceptable, or '' if it is fine."""
        for f in fields(self):
            reason = check_parameter(f.name, getattr(self, f.name))
            if reason:
                return reason
        if not min(self.friction_coefficient) / self.safety_factor >= MU_MIN:
            return (f'friction_coefficient / safety_factor must be at least {MU_MIN:g}, got '
                    f'{min(self.friction_coefficient) / self.safety_factor!r}')
        if not self.max_normal_force > self.min_normal_force:
            return (f'max_normal_force ({self.max_normal_force:g} N) must exceed '
                    f'min_normal_force ({self.min_normal_force:g} N)')
        return ''

    def as_mapping(self):
        """Return ``{parameter name: value}`` (tuples for the arrays)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def mu(self):
        """Friction coefficient per finger, shape (3,)."""
        return np.broadcast_to(np.asarray(self.friction_coefficient, dtype=float), (3,)).copy()

    @property
    def stamp_tolerance_ns(self):
        """``stamp_tolerance`` in integer nanoseconds."""
        return int(round(self.stamp_tolerance * 1e9))


def pair_decision(contacts_stamp_ns, wrench_stamp_ns, tolerance_ns):
    """
    Return ``(paired, stamp_ns)`` for the latest contacts and wrench stamps.

    They pair if ``|contacts - wrench| <= tolerance_ns``, or if the contacts
    are stamped 0 (static contacts pair with any wrench). ``stamp_ns`` is the
    stamp the outputs carry: the newer of the two.
    """
    stamp_ns = max(contacts_stamp_ns, wrench_stamp_ns)
    if contacts_stamp_ns == 0:
        return True, stamp_ns
    return abs(contacts_stamp_ns - wrench_stamp_ns) <= tolerance_ns, stamp_ns


@dataclass(frozen=True)
class Pairing:
    """
    What the pairing rule made of one message of a stream (see :func:`pair_events`).

    ``contacts_index`` / ``wrench_index`` index the latest message of each
    kind at that point (``None`` before the first), ``outcome`` is
    ``ANSWERED`` (a pair to solve), ``WAITING`` or ``STALE``.
    """

    index: int
    trigger: str
    contacts_index: object
    wrench_index: object
    outcome: str
    stamp_ns: int


def pair_events(events, tolerance_ns):
    """
    Pair a stream of messages the way the node does (stamps only).

    Parameters
    ----------
    events : iterable of (kind, stamp_ns)
        ``kind`` is :data:`CONTACTS` or :data:`EXTERNAL_WRENCH`, in arrival order.
    tolerance_ns : int
        The stamp tolerance [ns].

    Returns
    -------
    list of Pairing
        One per event. Frame checks and message validity are not part of
        this rule; :class:`Pipeline` applies them on top.

    """
    latest = {CONTACTS: None, EXTERNAL_WRENCH: None}
    stamps = {}
    out = []
    for index, (kind, stamp_ns) in enumerate(events):
        if kind not in latest:
            raise ValueError(f'event kind must be {CONTACTS!r} or {EXTERNAL_WRENCH!r}, '
                             f'got {kind!r}')
        latest[kind] = index
        stamps[kind] = int(stamp_ns)
        if None in latest.values():
            out.append(Pairing(index, kind, latest[CONTACTS], latest[EXTERNAL_WRENCH],
                               WAITING, int(stamp_ns)))
            continue
        paired, stamp = pair_decision(stamps[CONTACTS], stamps[EXTERNAL_WRENCH], tolerance_ns)
        out.append(Pairing(index, kind, latest[CONTACTS], latest[EXTERNAL_WRENCH],
                           ANSWERED if paired else STALE, stamp))
    return out


@dataclass(frozen=True, eq=False)
class PairResult:
    """
    The answer to one contacts/wrench pair.

    Attributes
    ----------
    stamp_ns : int
        Newer of the two input stamps [ns]; the outputs' stamp.
    frame_id : str
        The contacts' frame; the outputs' frame.
    normal_forces : ndarray, shape (3,)
        ``N_i`` [N], contact order (what is published).
    friction_wrenches : ndarray, shape (3, 6)
        ``F_i`` [N; N m], the wrench finger ``i`` must exert tangentially,
        moment about the frame origin.
    slip_margin, friction_use : ndarray, shape (3,)
        As in ``GripResult``, for the published forces.
    status : str
        Solver status, ``'optimal'`` or ``'infeasible'``.
    best_effort : bool
        True if the published forces do not satisfy every friction cone.
    policy : str
        ``'solver'``, or ``'max_force'`` when ``on_infeasible`` replaced them.
    margin : float
        The grasp's singularity margin.
    solve_time : float
        Wall time of the solve [s].
    trigger : str
        :data:`CONTACTS` or :data:`EXTERNAL_WRENCH`.
    basis_reused, warm_started : bool
        Whether the grasp's basis was reused and the solver warm-started.
    points, normals : ndarray, shape (3, 3)
        Contact points [m] and unit inward normals used.
    tangent_frames : ndarray, shape (3, 2, 3)
        ``t1_i, t2_i`` spanning each tangent plane.
    mu : ndarray, shape (3,)
        Friction coefficients used.
    load : ndarray, shape (6,)
        The external wrench solved for.
    grip : GripResult
        The solver's result, as returned.

    """

    stamp_ns: int
    frame_id: str
    normal_forces: np.ndarray
    friction_wrenches: np.ndarray
    slip_margin: np.ndarray
    friction_use: np.ndarray
    status: str
    best_effort: bool
    policy: str
    margin: float
    solve_time: float
    trigger: str
    basis_reused: bool
    warm_started: bool
    points: np.ndarray
    normals: np.ndarray
    tangent_frames: np.ndarray
    mu: np.ndarray
    load: np.ndarray
    grip: object

    @property
    def required_mu(self):
        """
        Return the smallest common friction coefficient that would hold the load.

        ``GripResult.required_mu``: a second solve, done on first access only
        (the node reads it for diagnostics, not for every answer).
        """
        return float(self.grip.required_mu)


@dataclass(frozen=True)
class Outcome:
    """
    What became of one incoming message.

    ``kind`` is one of :data:`OUTCOMES`; ``result`` is set for ``ANSWERED``
    (publish it) and for ``INFEASIBLE`` (computed, not published); ``reason``
    says why nothing was published otherwise.
    """

    kind: str
    trigger: str
    reason: str = ''
    result: PairResult = None

    @property
    def publish(self):
        """Say whether the node publishes ``result``."""
        return self.kind == ANSWERED


@dataclass
class Counters:
    """
    Messages received per kind and outcomes, since start-up.

    ``received_contacts + received_wrench`` equals the sum of the outcome
    counters; ``infeasible_solves`` counts every infeasible solve, published
    (``best_effort``/``max_force``) or not (``none``, outcome ``infeasible``).
    """

    received_contacts: int = 0
    received_wrench: int = 0
    answered: int = 0
    waiting: int = 0
    invalid: int = 0
    stale: int = 0
    frame_mismatch: int = 0
    singular: int = 0
    infeasible: int = 0
    error: int = 0
    infeasible_solves: int = 0

    def as_dict(self):
        """Return the counters as ``{name: count}``."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class DiagnosticReport:
    """One status for ``/diagnostics``: level (0 OK, 1 WARN, 2 ERROR), message, values."""

    level: int
    message: str
    values: tuple = field(default=())


def _frozen(a):
    a.setflags(write=False)
    return a


@dataclass
class _Latest:
    """The latest message of one kind: parsed data, or why it is unusable."""

    data: object = None
    error_kind: str = ''
    reason: str = ''


class Pipeline:
    """
    Latest-of-each pairing, solving and counting; see the module docstring for the rules.

    Not thread-safe: the caller serialises calls (the node holds a lock).

    Parameters
    ----------
    settings : Settings
        Must be valid (:meth:`Settings.validate` returns '').
    clock : callable
        Returns seconds (monotonic) for the solve time; ``time.perf_counter``.

    """

    def __init__(self, settings=None, clock=time.perf_counter):
        settings = Settings() if settings is None else settings
        reason = settings.validate()
        if reason:
            raise ValueError(reason)
        self._settings = settings
        self._mu = _frozen(settings.mu)
        self._clock = clock
        self.counters = Counters()
        self._contacts = _Latest()
        self._wrench = _Latest()
        self._grasp = None
        self._grasp_key = None
        self._grasp_geometry = None
        self._warm = None
        self._basis_reused = False
        self._raw_contacts = None
        self.last_outcome = None
        self.last_result = None
        self._window = self.counters.as_dict()
        self._window_max_solve = 0.0

    @property
    def settings(self):
        """Return the settings in force."""
        return self._settings

    def update_settings(self, settings):
        """
        Switch to ``settings`` if valid; return the reason if not ('' on success).

        A change rebuilds the grasp from the latest contacts (the normal
        orientation may have changed) and drops the warm start, so the next
        solve uses the new values.
        """
        reason = settings.validate()
        if reason:
            return reason
        if settings != self._settings:
            self._settings = settings
            self._mu = _frozen(settings.mu)
            self._warm = None
            self._grasp_key = None
            if self._raw_contacts is not None:
                self._set_contacts(self._raw_contacts)
        return ''

    # Input side -------------------------------------------------------------

    def on_contacts(self, msg):
        """Take one contacts message (PoseArray or PointCloud2 per ``contacts_type``)."""
        self.counters.received_contacts += 1
        try:
            if self._settings.contacts_type == 'point_cloud2':
                contacts = contacts_from_point_cloud2(msg)
            else:
                contacts = contacts_from_pose_array(msg)
        except MessageError as exc:
            self._raw_contacts = None
            self._grasp, self._grasp_key, self._warm = None, None, None
            self._contacts = _Latest(None, INVALID, f'contacts: {exc}')
            return self._finish(INVALID, CONTACTS, self._contacts.reason)
        except Exception as exc:  # a message of the wrong shape altogether
            self._raw_contacts = None
            self._grasp, self._grasp_key, self._warm = None, None, None
            self._contacts = _Latest(None, INVALID, f'contacts: unreadable message: {exc!r}')
            return self._finish(INVALID, CONTACTS, self._contacts.reason)
        self._raw_contacts = contacts
        self._set_contacts(contacts)
        return self._attempt(CONTACTS)

    def on_wrench(self, msg):
        """Take one ``geometry_msgs/WrenchStamped`` on ``external_wrench``."""
        self.counters.received_wrench += 1
        try:
            self._wrench = _Latest(wrench_from_msg(msg))
        except MessageError as exc:
            self._wrench = _Latest(None, INVALID, f'external_wrench: {exc}')
        except Exception as exc:
            self._wrench = _Latest(None, INVALID,
                                   f'external_wrench: unreadable message: {exc!r}')
        if self._wrench.error_kind:
            return self._finish(INVALID, EXTERNAL_WRENCH, self._wrench.reason)
        return self._attempt(EXTERNAL_WRENCH)

    def _set_contacts(self, contacts):
        """Make ``contacts`` the latest; reuse the grasp if the geometry is unchanged."""
        normals = contacts.normals if self._settings.normals_point_into_object \
            else -contacts.normals
        key = (contacts.frame_id, contacts.points.tobytes(), normals.tobytes())
        if key == self._grasp_key:
            self._basis_reused = True
            self._contacts = _Latest(contacts, self._contacts.error_kind, self._contacts.reason)
            return
        self._basis_reused = False
        self._grasp_key = key
        self._grasp_geometry = None
        self._warm = None
        try:
            self._grasp = Grasp(contacts.points, normals)
            self._contacts = _Latest(contacts)
        except SingularGraspError as exc:
            self._grasp = None
            self._contacts = _Latest(contacts, SINGULAR, f'contacts: {exc}')
        except GraspError as exc:
            self._grasp = None
            self._contacts = _Latest(contacts, INVALID, f'contacts: {exc}')
        except Exception as exc:  # a library failure must not take the node down
            self._grasp = None
            self._contacts = _Latest(contacts, ERROR, f'contacts: grasp failed: {exc!r}')

    def _attempt(self, trigger):
        """Apply rules 2-9 after a usable or unusable message of kind ``trigger``."""
        own, other = ((self._contacts, self._wrench) if trigger == CONTACTS
                      else (self._wrench, self._contacts))
        if own.error_kind:
            return self._finish(own.error_kind, trigger, own.reason)
        if other.data is None and not other.error_kind:
            missing = EXTERNAL_WRENCH if trigger == CONTACTS else CONTACTS
            return self._finish(WAITING, trigger, f'waiting for {missing}')
        if other.error_kind:
            return self._finish(other.error_kind, trigger, other.reason)
        contacts, wrench = self._contacts.data, self._wrench.data
        if wrench.frame_id != contacts.frame_id:
            return self._finish(
                FRAME_MISMATCH, trigger,
                f'external_wrench frame {wrench.frame_id!r} differs from contacts frame '
                f'{contacts.frame_id!r}')
        settings = self._settings
        paired, stamp_ns = pair_decision(contacts.stamp_ns, wrench.stamp_ns,
                                         settings.stamp_tolerance_ns)
        if not paired:
            return self._finish(
                STALE, trigger,
                f'stamps differ by {abs(contacts.stamp_ns - wrench.stamp_ns) * 1e-9:.6f} s '
                f'> stamp_tolerance {settings.stamp_tolerance:g} s')
        return self._solve(trigger, stamp_ns, contacts, wrench)

    def _solve(self, trigger, stamp_ns, contacts, wrench):
        settings = self._settings
        grasp = self._grasp
        mu = self._mu
        warm = self._warm
        if self._grasp_geometry is None:  # once per grasp: these allocate on every access
            arrays = [np.array(a) for a in (grasp.points, grasp.normals, grasp.tangent_frames)]
            for a in arrays:
                a.setflags(write=False)  # shared by every result on this grasp
            self._grasp_geometry = (*arrays, float(grasp.margin))
        points, normals, frames, margin = self._grasp_geometry
        t0 = self._clock()
        try:
            res = grasp.min_normal_forces(
                wrench.wrench, mu, safety_factor=settings.safety_factor,
                min_force=settings.min_normal_force, max_force=settings.max_normal_force,
                objective=settings.objective, warm_start=warm)
        except Exception as exc:  # never let a solver failure escape
            self._warm = None
            return self._finish(ERROR, trigger, f'solver failed: {exc!r}')
        solve_time = self._clock() - t0
        self._warm = getattr(res, 'warm_start', None)
        status = str(res.status)
        normal_forces = np.asarray(res.normal_forces, dtype=float)
        friction_wrenches = np.asarray(res.friction_wrenches, dtype=float)
        slip_margin = np.asarray(res.slip_margin, dtype=float)
        friction_use = np.asarray(res.friction_use, dtype=float)
        best_effort = bool(res.best_effort)
        policy = 'solver'
        infeasible = status != 'optimal'
        if infeasible and settings.on_infeasible == 'max_force':
            policy = 'max_force'
            normal_forces = np.full(3, settings.max_normal_force)
            friction_wrenches = np.asarray(grasp.friction_wrenches(wrench.wrench, normal_forces))
            # as GripResult: the physical mu, no safety factor
            friction_use = np.linalg.norm(friction_wrenches[:, :3], axis=1) / (mu * normal_forces)
            slip_margin = 1.0 - friction_use
            best_effort = True  # infeasible: no forces within the limits hold every cone
        result = PairResult(
            stamp_ns=stamp_ns, frame_id=contacts.frame_id, normal_forces=normal_forces,
            friction_wrenches=friction_wrenches, slip_margin=slip_margin,
            friction_use=friction_use, status=status,
            best_effort=best_effort, policy=policy, margin=margin,
            solve_time=solve_time, trigger=trigger, basis_reused=self._basis_reused,
            warm_started=warm is not None, points=points, normals=normals,
            tangent_frames=frames, mu=mu, load=wrench.wrench, grip=res)
        self._basis_reused = True  # the next solve on these contacts reuses this basis
        self._window_max_solve = max(self._window_max_solve, solve_time)
        if not (np.isfinite(normal_forces).all() and np.isfinite(friction_wrenches).all()):
            self._warm = None
            return self._finish(ERROR, trigger,
                                f'solver returned non-finite forces {normal_forces.tolist()}')
        self.last_result = result
        if infeasible:
            self.counters.infeasible_solves += 1
            if settings.on_infeasible == 'none':
                return self._finish(INFEASIBLE, trigger,
                                    f'infeasible (required mu {result.required_mu:.4g}); '
                                    "on_infeasible is 'none'", result)
        reason = '' if not infeasible else (
            f'infeasible (required mu {result.required_mu:.4g}); published {policy}')
        return self._finish(ANSWERED, trigger, reason, result)

    def _finish(self, kind, trigger, reason, result=None):
        setattr(self.counters, kind, getattr(self.counters, kind) + 1)
        outcome = Outcome(kind, trigger, reason, result)
        self.last_outcome = outcome
        return outcome

    # Reporting --------------------------------------------------------------

    def diagnostics(self):
        """
        Return the status since the previous call and start a new window.

        Level rules: ERROR if the last message ended ``invalid``, ``singular``,
        ``frame_mismatch``, ``infeasible`` or ``error``, or its answer is
        best effort; WARN if nothing was answered yet, the last message was
        ``waiting`` or ``stale``, or any message since the previous report
        went unanswered for another reason than ``waiting``; OK otherwise.
        """
        counts = self.counters.as_dict()
        since = {k: counts[k] - self._window[k] for k in counts}
        unanswered = sum(since[k] for k in OUTCOMES if k not in (ANSWERED, WAITING))
        last = self.last_outcome
        result = self.last_result
        if last is None:
            level, message = WARN, 'waiting for contacts and external_wrench'
        elif last.kind in (INVALID, SINGULAR, FRAME_MISMATCH, INFEASIBLE, ERROR):
            level, message = ERROR_LEVEL, f'{last.kind}: {last.reason}'
        elif last.kind in (WAITING, STALE):
            level, message = WARN, f'{last.kind}: {last.reason}'
        elif last.result.best_effort:
            level, message = ERROR_LEVEL, f'answered best effort: {last.reason}'
        elif unanswered:
            level, message = WARN, (f'answered; {unanswered} of {unanswered + since[ANSWERED]} '
                                    'messages since the last report were not')
        else:
            level, message = OK, f'answered {since[ANSWERED]} pairs since the last report'
        values = [('last_outcome', '' if last is None else last.kind),
                  ('last_reason', '' if last is None else last.reason)]
        if result is not None:
            values += [
                ('status', result.status),
                ('policy', result.policy),
                ('stamp', f'{result.stamp_ns * 1e-9:.9f}'),
                ('frame_id', result.frame_id),
                ('required_mu', f'{result.required_mu:.6g}'),
                ('singularity_margin', f'{result.margin:.6g}'),
                ('solve_time_ms', f'{result.solve_time * 1e3:.4f}'),
                ('solve_time_max_ms', f'{self._window_max_solve * 1e3:.4f}')]
            values += [(f'normal_force_{i + 1}', f'{v:.6g}')
                       for i, v in enumerate(result.normal_forces)]
            values += [(f'slip_margin_{i + 1}', f'{v:.6g}')
                       for i, v in enumerate(result.slip_margin)]
        values += [(k, str(v)) for k, v in counts.items()]
        self._window = counts
        self._window_max_solve = 0.0
        return DiagnosticReport(level, message, tuple(values))
