"""
Offline replay: read a rosbag2 bag, solve every pair as the node would, write a bag.

``grasp-friction replay IN_BAG -o OUT_BAG`` (see :mod:`grasp_friction_node.cli`)
calls :func:`replay`. The bag is read and written with the pure-Python
``rosbags`` library (sqlite3 and mcap storage), so no ROS install is needed.

How the replay stays equal to the live node
-------------------------------------------
The input messages are fed, in the bag's receive-time order, to the node's own
:class:`~grasp_friction_node.pipeline.Pipeline`, which applies every rule
(parsing by :mod:`~grasp_friction_node.messages`, latest-of-each pairing, stamp
tolerance, frame check, basis reuse, infeasible policy, never-NaN) exactly as
the node does. Only the *solve* differs: before a chunk of messages is fed, the
pairs the pipeline will ask for are predicted with the pipeline's own pairing
rule (:func:`~grasp_friction_node.pipeline.pair_events`) and solved in one
batched call of ``Grasp.min_normal_forces``. When the pipeline then asks for a
solve, the answer is taken from the batch **only if** the grasp and the load
it asks about match the predicted ones (bit-equal load and settings, geometry
equal to 1e-12) and the batched solve found it feasible; otherwise the
pipeline's own single-grasp solve runs (an infeasible pair's best effort is not
unique, and the batched solver may pick another one). A wrong prediction
therefore costs speed, never correctness; :class:`ReplaySummary` counts both
paths.

Outputs are the node's: ``normal_forces`` (``std_msgs/Float64MultiArray``,
labelled with ``joint_names``) and ``friction_wrench/finger_{1,2,3}``
(``geometry_msgs/WrenchStamped``, stamped with the pair's stamp, in the
contacts' frame), each written at the receive time of the message that
triggered the pair. ``markers`` and ``/diagnostics`` are not replayed: the node
rate-limits both by wall-clock time.

Every output (bag, CSV, PNG) is first written to a hidden temporary directory
beside its target and renamed into place at the very end; on any failure the
temporaries are removed, so no partial output is left behind. An existing
output path is refused before anything is read.

"""

from dataclasses import dataclass, field, fields, replace
import math
import os
from pathlib import Path
import shutil
import sys
import tempfile
import time

import numpy as np

from .decomposition import Grasp, GraspStatus
from .messages import build_header, build_normal_forces, build_wrench_stamped
from .messages import contacts_from_point_cloud2, contacts_from_pose_array
from .messages import MessageTypes, normal_forces_layout
from .pipeline import ANSWERED, CONTACTS, EXTERNAL_WRENCH, INFEASIBLE, OUTCOMES
from .pipeline import pair_events, Pipeline, Settings

#: ROS message type of the contacts topic for each ``contacts_type``.
CONTACTS_MSGTYPES = {'pose_array': 'geometry_msgs/msg/PoseArray',
                     'point_cloud2': 'sensor_msgs/msg/PointCloud2'}
WRENCH_MSGTYPE = 'geometry_msgs/msg/WrenchStamped'
NORMAL_FORCES_MSGTYPE = 'std_msgs/msg/Float64MultiArray'
#: Bag storage plugins, by the name used on the command line.
STORAGES = ('mcap', 'sqlite3')
#: Messages fed to the pipeline per batched solve.
CHUNK = 8192
#: Answers serialised and handed to the bag writer at a time.
WRITE_BATCH = 1024
#: Largest difference (in units of the contact radius) between the predicted and
#: the actual unit normals / points for a batched answer to be used.
GEOMETRY_MATCH = 1e-12


class ReplayError(Exception):
    """A problem with the user's input or output paths; the message says which."""


@dataclass(frozen=True)
class Topics:
    """Topic names: the node's by default (relative names resolve to ``/name``)."""

    contacts: str = 'contacts'
    external_wrench: str = 'external_wrench'
    normal_forces: str = 'normal_forces'
    friction_wrench: str = 'friction_wrench/finger_'

    def resolved(self, name):
        """Return ``name`` as an absolute topic name (``contacts`` -> ``/contacts``)."""
        value = getattr(self, name)
        return value if value.startswith('/') else '/' + value

    def friction(self, i):
        """Return the absolute name of finger ``i``'s (0-based) friction wrench topic."""
        return self.resolved('friction_wrench') + str(i + 1)


@dataclass
class ReplaySummary:
    """
    What a replay read, solved and wrote.

    ``counters`` are the pipeline's (:class:`~grasp_friction_node.pipeline.Counters`):
    ``answered`` pairs were written, ``infeasible_solves`` counts every infeasible
    solve, ``invalid`` and ``singular`` unusable messages. ``batched`` solves
    were answered from the batch, ``single`` by the pipeline's own solve.
    """

    in_bag: str
    out_bag: str = None
    csv: str = None
    plot: str = None
    storage: str = None
    messages: int = 0
    contacts_messages: int = 0
    wrench_messages: int = 0
    ignored_messages: int = 0
    written_messages: int = 0
    counters: dict = field(default_factory=dict)
    batched: int = 0
    single: int = 0
    seconds: float = 0.0

    @property
    def pairs(self):
        """Pairs answered (published by the node, written by the replay)."""
        return self.counters.get(ANSWERED, 0)

    @property
    def infeasible(self):
        """Solves with no forces inside every friction cone."""
        return self.counters.get('infeasible_solves', 0)

    @property
    def invalid(self):
        """Messages that could not be used (bad values, singular grasp)."""
        return self.counters.get('invalid', 0) + self.counters.get('singular', 0)

    def lines(self):
        """Return the human-readable summary, one string per line."""
        c = self.counters
        out = [f'replay: {self.in_bag}' + (f' -> {self.out_bag} ({self.storage})'
                                           if self.out_bag else ''),
               f'  messages    {self.messages} read: {self.contacts_messages} contacts, '
               f'{self.wrench_messages} external_wrench'
               + (f', {self.ignored_messages} on other topics ignored'
                  if self.ignored_messages else ''),
               f'  pairs       {self.pairs} answered, {self.infeasible} infeasible, '
               f'{self.invalid} invalid']
        others = [f'{k} {c.get(k, 0)}' for k in OUTCOMES
                  if k not in (ANSWERED, 'invalid') and c.get(k, 0)]
        if others:
            out.append('  unanswered  ' + ', '.join(others))
        if self.out_bag:
            out.append(f'  wrote       {self.written_messages} messages to {self.out_bag}')
        for label, path in (('table', self.csv), ('plot', self.plot)):
            if path:
                out.append(f'  {label:<11} {path}')
        rate = self.pairs / self.seconds if self.seconds > 0 else float('nan')
        out.append(f'  time        {self.seconds:.2f} s ({rate:,.0f} pairs/s)')
        return out


# -- parameters -------------------------------------------------------------------------

def load_params_file(path):
    """
    Return ``{name: value}`` from a node parameters YAML file.

    Accepts the node's ``config/params.yaml`` layout: ``<node name>:
    ros__parameters: {...}`` (any node name, with or without a leading ``/``)
    and the ``/**`` wildcard; wildcard values are applied first.

    Raises
    ------
    ReplayError
        If the file is missing, not YAML, or has no ``ros__parameters``.

    """
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ReplayError(f'cannot read parameters file {path}: {exc.strerror}') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ReplayError(f'parameters file {path} is not valid YAML: {exc}') from None
    if not isinstance(data, dict):
        raise ReplayError(f'parameters file {path}: expected a mapping at the top level')
    sections = []
    for key, value in data.items():
        if isinstance(value, dict) and isinstance(value.get('ros__parameters'), dict):
            sections.append((0 if str(key) == '/**' else 1, value['ros__parameters']))
    if not sections:
        raise ReplayError(f"parameters file {path}: no '<node>: ros__parameters:' section")
    values = {}
    for _, section in sorted(sections, key=lambda s: s[0]):
        values.update(section)
    return values


def make_settings(params_file=None, overrides=None):
    """
    Return node :class:`~grasp_friction_node.pipeline.Settings`.

    Defaults, then ``params_file`` (a node params YAML), then ``overrides``
    (``{parameter name: value}``).

    Raises
    ------
    ReplayError
        For an unreadable file, an unknown parameter or a bad value.

    """
    values = {}
    if params_file is not None:
        values.update(load_params_file(params_file))
    values.update(overrides or {})
    try:
        return Settings.from_mapping(values)
    except ValueError as exc:
        where = f' (from {params_file})' if params_file is not None else ''
        raise ReplayError(f'bad parameters{where}: {exc}') from None


# -- bag access -------------------------------------------------------------------------

def _typestore():
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def storage_of(path):
    """Return ``'mcap'`` or ``'sqlite3'``: the storage of an existing bag (dir or file)."""
    path = Path(path)
    files = [path] if path.is_file() else list(path.iterdir())
    return 'mcap' if any(f.suffix == '.mcap' for f in files) else 'sqlite3'


def open_bag(path):
    """
    Open a rosbag2 bag (a directory with ``metadata.yaml``, or one .mcap/.db3 file).

    Returns an open ``rosbags.rosbag2.Reader``; the caller closes it.

    Raises
    ------
    ReplayError
        If the bag is missing or cannot be opened (corrupt metadata or storage).

    """
    from rosbags.rosbag2 import Reader

    path = Path(path)
    if not path.exists():
        raise ReplayError(f'input bag {path} does not exist')
    try:
        reader = Reader(path)
        reader.open()
    except FileNotFoundError:
        raise ReplayError(f'input bag {path} is not a rosbag2 bag: no metadata.yaml '
                          '(give the bag directory, or a .mcap or .db3 file)') from None
    except Exception as exc:  # rosbags raises ReaderError, sqlite3 and struct errors
        raise ReplayError(f'input bag {path} cannot be read (corrupt?): {_why(exc)}') from None
    return reader


def _why(exc):
    """Return a one-line reason for an exception from rosbags or the storage."""
    text = str(exc).strip().splitlines()
    return f'{type(exc).__name__}: {text[0]}' if text else type(exc).__name__


def _find_connection(reader, topic, expected_type, what, hint=''):
    """
    Return the connections of ``topic``; raise ReplayError if absent or mistyped.

    ``/name`` also matches a bag topic recorded without the leading slash.
    """
    conns = [c for c in reader.connections if c.topic in (topic, topic.lstrip('/'))]
    if not conns:
        have = ', '.join(f'{c.topic} ({c.msgtype})' for c in reader.connections) or 'none'
        raise ReplayError(f'input bag has no {what} topic {topic!r}; its topics: {have}')
    bad = sorted({c.msgtype for c in conns if c.msgtype != expected_type})
    if bad:
        raise ReplayError(f'topic {topic!r} has type {", ".join(bad)}, expected '
                          f'{expected_type}{hint}')
    return conns


# -- fast serialisation of the outputs --------------------------------------------------

class _Encoder:
    """
    Serialise the replay's output messages, many at once.

    A template message is built with the node's builders
    (:func:`~grasp_friction_node.messages.build_wrench_stamped`,
    :func:`~grasp_friction_node.messages.build_normal_forces`) and serialised by
    rosbags; a batch is that template with its stamp and float64 fields
    overwritten in place. The template is checked once against a direct
    serialisation of sentinel values; if the layout is not the expected one,
    every message is serialised one by one instead.
    """

    def __init__(self, typestore, joint_names):
        self._ts = typestore
        self._types = MessageTypes.from_typestore(typestore)
        self._layout = normal_forces_layout(self._types, joint_names)
        self._wrench_templates = {}
        self._forces_template = self._checked(
            lambda values: self._serialize_forces(values[:3]), 3, with_stamp=False)

    def _serialize_wrench(self, stamp_ns, frame_id, wrench):
        msg = build_wrench_stamped(self._types, build_header(self._types, stamp_ns, frame_id),
                                   wrench)
        return bytes(self._ts.serialize_cdr(msg, WRENCH_MSGTYPE))

    def _serialize_forces(self, forces):
        msg = build_normal_forces(self._types, self._layout, forces)
        return bytes(self._ts.serialize_cdr(msg, NORMAL_FORCES_MSGTYPE))

    @staticmethod
    def _patch(template, count, stamps_ns, values):
        """Return ``count`` copies of ``template`` with stamps and trailing doubles set."""
        n = len(values)
        rows = np.tile(np.frombuffer(template, np.uint8), (n, 1))
        if stamps_ns is not None:
            sec, nanosec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
            rows[:, 4:8] = sec.astype('<i4').view(np.uint8).reshape(n, 4)
            rows[:, 8:12] = nanosec.astype('<u4').view(np.uint8).reshape(n, 4)
        rows[:, len(template) - 8 * count:] = np.ascontiguousarray(
            values, dtype='<f8').view(np.uint8).reshape(n, 8 * count)
        return rows

    def _checked(self, serialize, count, with_stamp, stamp_ns=1_234_567_890_123_456_789):
        """Return a template if patching reproduces ``serialize`` exactly, else None."""
        sentinel = np.array([1.5, -2.25, 3.125, -4.0625, 5.5, -6.75][:count])
        template = serialize(np.zeros(6))
        if template[:2] != b'\x00\x01':  # little-endian CDR only
            return None
        expect = serialize(sentinel)
        got = self._patch(template, count, [stamp_ns] if with_stamp else None,
                          sentinel[None, :]).tobytes()
        return template if got == expect else None

    def wrench_stamped(self, stamps_ns, frame_id, wrenches):
        """Return serialised ``WrenchStamped`` messages, one per row of ``wrenches (n, 6)``."""
        if frame_id not in self._wrench_templates:
            stamp = 1_234_567_890_123_456_789
            self._wrench_templates[frame_id] = self._checked(
                lambda values: self._serialize_wrench(stamp, frame_id, values), 6,
                with_stamp=True, stamp_ns=stamp)
        template = self._wrench_templates[frame_id]
        if template is None:
            return [self._serialize_wrench(s, frame_id, w) for s, w in zip(stamps_ns, wrenches)]
        return _split(self._patch(template, 6, stamps_ns, wrenches))

    def normal_forces(self, forces):
        """Return serialised ``Float64MultiArray`` messages, one per row of ``forces (n, 3)``."""
        if self._forces_template is None:
            return [self._serialize_forces(f) for f in forces]
        return _split(self._patch(self._forces_template, 3, None, forces))


def _split(rows):
    """Return the rows of a 2-D uint8 array as a list of bytes objects."""
    if len(rows) == 0:
        return []
    blob = rows.tobytes()
    size = rows.shape[1]
    return [blob[i:i + size] for i in range(0, len(blob), size)]


# -- the batched solve ------------------------------------------------------------------

class _Answer:
    """One member of a batched ``GripResult``, with the same attribute names."""

    def __init__(self, names, values):
        for name, value in zip(names, values):
            setattr(self, name, value)


def _rows(result, batch, skip=()):
    """
    Return ``(names, per-field sequences)`` to pick member ``j`` of a batched result.

    The names are the result's public fields and properties (a property such as a
    lazily computed ``required_mu`` is evaluated here, once for the whole batch);
    those in ``skip`` are not evaluated and read NaN.
    """
    names, seqs = [], []
    public = [f.name for f in fields(result) if not f.name.startswith('_')]
    public += [name for name, value in vars(type(result)).items()
               if isinstance(value, property) and not name.startswith('_')
               and name not in public]
    for name in public:
        v = math.nan if name in skip else getattr(result, name)
        if isinstance(v, np.ndarray) and v.shape[:1] == (batch,):
            v = v.tolist() if v.ndim == 1 else list(v)
        else:
            v = [v] * batch
        names.append(name)
        seqs.append(v)
    return names, seqs


class _BatchAnswers:
    """
    Batched solves of the pairs the pipeline is predicted to ask for, one chunk at a time.

    :meth:`prepare` takes a chunk of messages, predicts the pairs with
    :func:`~grasp_friction_node.pipeline.pair_events` and solves them together.
    :meth:`answer` is called from inside the pipeline's solve (via
    :class:`_AnsweringGrasp`) and returns the batched result for the message
    being fed, or None if the request differs from the prediction.
    """

    def __init__(self, settings, required_mu=True):
        self.settings = settings
        self._skip = () if required_mu else ('required_mu',)
        self.current = -1
        self.batched = 0
        self.single = 0
        self._sign = 1.0 if settings.normals_point_into_object else -1.0
        self._parse = (contacts_from_point_cloud2 if settings.contacts_type == 'point_cloud2'
                       else contacts_from_pose_array)
        self._geometry = {}
        self._last = {}
        self._candidate = []
        self._kw = (settings.safety_factor, settings.min_normal_force,
                    settings.max_normal_force, settings.objective)
        self._mu = settings.mu
        self._mu_bytes = self._mu.tobytes()
        self._checked = (None, None)

    def _contacts(self, msg, raw):
        """Return the predicted ``(geometry id, points, normals)`` of a contacts message."""
        key = bytes(raw[12:])  # everything after the CDR header and the stamp
        hit = self._geometry.get(key)
        if hit is None:
            if len(self._geometry) >= 4096:
                self._geometry.clear()
            try:
                c = self._parse(msg)
                hit = (len(self._geometry), c.points, c.normals * self._sign)
            except Exception:  # the pipeline will find it unusable and not ask
                hit = False
            self._geometry[key] = hit
        return hit or None

    def prepare(self, kinds, msgs, raws):
        """Predict and batch-solve the pairs of one chunk (lists in arrival order)."""
        events, items = [], []
        # Start from the latest message of each kind of the previous chunk (only the
        # latest of each kind matters, not their order).
        for kind, (stamp, item) in self._last.items():
            events.append((kind, stamp))
            items.append(item)
        offset = len(events)
        for kind, msg, raw in zip(kinds, msgs, raws):
            stamp = msg.header.stamp
            stamp = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
            if kind == EXTERNAL_WRENCH:
                item = raw[len(raw) - 48:] if len(raw) >= 60 else None  # the six doubles
            else:
                item = self._contacts(msg, raw)
            events.append((kind, stamp))
            items.append(item)
            self._last[kind] = (stamp, item)
        pairing = pair_events(events, self.settings.stamp_tolerance_ns)[offset:]

        candidate = [-1] * len(kinds)
        geo, loads = [], []
        for k, pr in enumerate(pairing):
            if pr.outcome == ANSWERED:
                c, w = items[pr.contacts_index], items[pr.wrench_index]
                if c is not None and w is not None:
                    candidate[k] = len(geo)
                    geo.append(c)
                    loads.append(w)
        n = len(geo)
        loads = np.frombuffer(b''.join(loads), '<f8').reshape(n, 6).astype(float)
        grasp = None
        if n:
            grasp = Grasp(np.array([c[1] for c in geo]), np.array([c[2] for c in geo]))
            # The pipeline refuses non-finite wrenches and grasps that are not OK: keep
            # them out of the batch (the batched solver also rejects a non-finite load).
            keep = np.isfinite(loads).all(axis=1) & (grasp.status == GraspStatus.OK)
            if not keep.all():
                keep = np.flatnonzero(keep)
                renumber = np.full(n, -1)
                renumber[keep] = np.arange(len(keep))
                candidate = [int(renumber[j]) if j >= 0 else -1 for j in candidate]
                geo = [geo[j] for j in keep]
                loads = loads[keep]
                n = len(keep)
                grasp = Grasp(np.array([c[1] for c in geo]),
                              np.array([c[2] for c in geo])) if n else None
        self._candidate = candidate
        self._batch = n
        if n == 0:
            return
        self._loads = loads
        self._load_bytes = [row.tobytes() for row in self._loads]
        self._geo_id = [c[0] for c in geo]
        self._points = grasp.points
        self._normals = grasp.normals
        with np.errstate(all='ignore'):
            result = grasp.min_normal_forces(
                self._loads, self._mu, safety_factor=self._kw[0], min_force=self._kw[1],
                max_force=self._kw[2], objective=self._kw[3])
        self._names, self._seqs = _rows(result, n, self._skip)
        # Only optimal answers are used: the batched solver's best effort for an
        # infeasible pair may differ from the single-grasp one (the minimiser of the worst
        # ratio is not unique), so the pipeline solves those pairs itself, as the node.
        self._usable = (np.atleast_1d(result.status) == 'optimal').tolist()
        self._checked = (None, None)

    def answer(self, grasp, load, mu, kwargs):
        """Return the batched ``GripResult`` for the message being fed, or None."""
        if not 0 <= self.current < len(self._candidate):
            return None
        j = self._candidate[self.current]
        if j < 0 or not self._usable[j]:
            return None
        if (kwargs.get('safety_factor'), kwargs.get('min_force'), kwargs.get('max_force'),
                kwargs.get('objective')) != self._kw:
            return None
        if (np.asarray(mu, dtype=float).tobytes() != self._mu_bytes
                or np.asarray(load, dtype=float).tobytes() != self._load_bytes[j]):
            return None
        geo = self._geo_id[j]
        checked_grasp, checked_geo = self._checked
        if checked_grasp is not grasp or checked_geo != geo:
            scale = max(float(np.abs(self._points[j]).max()), 1e-300)
            if not (np.abs(grasp.points - self._points[j]).max() <= GEOMETRY_MATCH * scale
                    and np.abs(grasp.normals - self._normals[j]).max() <= GEOMETRY_MATCH):
                return None
            self._checked = (grasp, geo)
        return _Answer(self._names, [seq[j] for seq in self._seqs])


class _AnsweringGrasp:
    """A :class:`~grasp_friction_node.Grasp` whose solves come from a batch when they can."""

    __slots__ = ('_grasp', '_answers', '_values')

    #: Read-only properties of a grasp that the pipeline reads on every solve; a grasp
    #: is immutable, so they are computed once.
    CACHED = frozenset(('points', 'normals', 'tangent_frames', 'margin', 'nu'))

    def __init__(self, grasp, answers):
        self._grasp = grasp
        self._answers = answers
        self._values = {}

    def __getattr__(self, name):
        if name in _AnsweringGrasp.CACHED:
            values = self._values
            if name not in values:
                values[name] = getattr(self._grasp, name)
            return values[name]
        return getattr(self._grasp, name)

    def min_normal_forces(self, load, mu, **kwargs):
        """Return the batched answer if it matches the request, else solve this grasp."""
        result = self._answers.answer(self._grasp, load, mu, kwargs)
        if result is None:
            self._answers.single += 1
            # The pipeline passes the warm start of the previous answer, which is the
            # batch's when that came from the batch; then start from this grasp's last
            # own solve instead (the answer does not depend on it, only the speed).
            if getattr(kwargs.get('warm_start'), 'shape', ()) != ():
                kwargs['warm_start'] = self._values.get('_warm')
            result = self._grasp.min_normal_forces(load, mu, **kwargs)
            self._values['_warm'] = getattr(result, 'warm_start', None)
            return result
        self._answers.batched += 1
        return result


class _ReplaySettings(Settings):
    """The same settings, with ``mu`` computed once (the pipeline reads it every solve)."""

    @classmethod
    def of(cls, settings):
        """Return ``settings`` as this class, with the same values."""
        new = cls(**settings.as_mapping())
        mu = Settings.mu.fget(new)
        mu.setflags(write=False)
        object.__setattr__(new, '_mu', mu)
        return new

    @property
    def mu(self):
        """Friction coefficient per finger, shape (3,) (read-only, shared)."""
        return self._mu


class _ReplayPipeline(Pipeline):
    """
    The node's :class:`~grasp_friction_node.pipeline.Pipeline`, answering from a batch.

    Every rule is the base class's; the only change is that the grasp it builds
    is wrapped in :class:`_AnsweringGrasp`.
    """

    def __init__(self, settings, answers):
        super().__init__(_ReplaySettings.of(settings))
        self._answers = answers

    def _set_contacts(self, contacts):
        super()._set_contacts(contacts)
        grasp = getattr(self, '_grasp', None)
        if grasp is not None and not isinstance(grasp, _AnsweringGrasp):
            self._grasp = _AnsweringGrasp(grasp, self._answers)


# -- outputs ----------------------------------------------------------------------------

class _AtomicOutputs:
    """
    Write outputs beside their targets in hidden directories; rename them at the end.

    ``path(target)`` returns where to write ``target`` for now. ``commit()``
    renames everything into place (refusing a target that appeared meanwhile);
    ``abort()`` (also on an exception inside ``with``) removes every temporary
    and anything this object already renamed.
    """

    def __init__(self, targets):
        self._targets = [Path(t) for t in targets if t is not None]
        for t in self._targets:
            if t.exists() or t.is_symlink():
                raise ReplayError(f'output {t} already exists; remove it or choose another path')
            if not t.parent.is_dir():
                raise ReplayError(f'output directory {t.parent} does not exist')
        if len({t.resolve() for t in self._targets}) != len(self._targets):
            raise ReplayError('the output paths must differ')
        self._tmp = {}
        self._done = []

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.abort()
        return False

    def path(self, target):
        """Return the temporary path to write ``target`` to."""
        target = Path(target)
        if target not in self._tmp:
            try:
                tmp = Path(tempfile.mkdtemp(prefix=f'.{target.name}.', suffix='.partial',
                                            dir=target.parent))
            except OSError as exc:
                raise ReplayError(f'cannot write in {target.parent}: {exc.strerror}') from None
            self._tmp[target] = tmp
        return self._tmp[target] / target.name

    def commit(self):
        """Rename every written output into place."""
        try:
            for target, tmp in self._tmp.items():
                src = tmp / target.name
                if not (src.exists() or src.is_symlink()):
                    continue
                if target.exists():
                    raise ReplayError(f'output {target} appeared while writing; not replaced')
                os.rename(src, target)
                self._done.append(target)
        except BaseException:
            self.abort()
            raise
        self._cleanup()

    def abort(self):
        """Remove every temporary and every output already renamed into place."""
        for target in self._done:
            _remove(target)
        self._done = []
        self._cleanup()

    def _cleanup(self):
        for tmp in self._tmp.values():
            _remove(tmp)
        self._tmp = {}


def _remove(path):
    path = Path(path)
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        try:
            path.unlink()
        except FileNotFoundError:
            pass


class Progress:
    """A one-line progress bar on a terminal (stderr); silent when not enabled."""

    def __init__(self, total, enabled, stream=None, label='replay'):
        self.total = max(int(total), 1)
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream
        self.label = label
        self._last = 0.0
        self._t0 = time.perf_counter()

    def update(self, done, force=False):
        """Redraw the bar for ``done`` items, at most 10 times a second."""
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < 0.1:
            return
        self._last = now
        frac = min(done / self.total, 1.0)
        width = 30
        bar = '#' * int(frac * width) + '-' * (width - int(frac * width))
        rate = done / max(now - self._t0, 1e-9)
        self.stream.write(f'\r{self.label} [{bar}] {frac * 100:5.1f}% {done}/{self.total} '
                          f'messages, {rate:,.0f}/s ')
        self.stream.flush()

    def close(self, done):
        """Draw the final state and end the line."""
        if self.enabled:
            self.update(done, force=True)
            self.stream.write('\n')
            self.stream.flush()


#: Columns of the ``--csv`` table, one row per message that reached a solve.
CSV_COLUMNS = (
    ['time_s', 'receive_time_ns', 'stamp_ns', 'trigger', 'outcome', 'status', 'published',
     'best_effort', 'policy', 'required_mu']
    + [f'normal_force_{i}' for i in (1, 2, 3)]
    + [f'friction_{c}_{i}' for i in (1, 2, 3)
       for c in ('fx', 'fy', 'fz', 'mx', 'my', 'mz')]
    + [f'friction_use_{i}' for i in (1, 2, 3)]
    + [f'slip_margin_{i}' for i in (1, 2, 3)]
)


class _Series:
    """Per-message results collected for the CSV table and the plot."""

    def __init__(self):
        self.rows = []          # (receive ns, outcome kind, trigger, PairResult or None)

    def add(self, t_ns, outcome):
        self.rows.append((t_ns, outcome.kind, outcome.trigger, outcome.result))

    def solved(self):
        """Return the rows that carry a solver result."""
        return [r for r in self.rows if r[3] is not None]

    def write_csv(self, path, t0_ns):
        import csv
        with open(path, 'w', newline='') as f:
            w = csv.writer(f)
            w.writerow(CSV_COLUMNS)
            for t_ns, kind, trigger, r in self.rows:
                if r is None:
                    continue
                w.writerow(
                    [f'{(t_ns - t0_ns) * 1e-9:.9f}', t_ns, r.stamp_ns, trigger, kind, r.status,
                     int(kind == ANSWERED), int(r.best_effort), r.policy, repr(r.required_mu)]
                    + [repr(float(v)) for v in r.normal_forces]
                    + [repr(float(v)) for v in np.ravel(r.friction_wrenches)]
                    + [repr(float(v)) for v in r.friction_use]
                    + [repr(float(v)) for v in r.slip_margin])

    def plot(self, path, t0_ns, mu, title):
        from .plot import plot_series
        rows = self.solved()
        unusable = [r for r in self.rows if r[3] is None and r[1] in (
            'invalid', 'singular', 'error', 'frame_mismatch')]
        merged = sorted([(r, False) for r in rows] + [(r, True) for r in unusable],
                        key=lambda x: x[0][0])
        n = len(merged)
        t = np.array([(r[0] - t0_ns) * 1e-9 for r, _ in merged])
        forces = np.full((n, 3), np.nan)
        use = np.full((n, 3), np.nan)
        req = np.full(n, np.nan)
        infeasible = np.zeros(n, bool)
        invalid = np.zeros(n, bool)
        for k, (r, bad) in enumerate(merged):
            if bad:
                invalid[k] = True
                continue
            res = r[3]
            forces[k] = res.normal_forces
            use[k] = res.friction_use
            req[k] = res.required_mu
            infeasible[k] = res.status != 'optimal' or r[1] == INFEASIBLE
        plot_series(path, t, forces, use, req, mu, infeasible, invalid, title=title)


# -- the replay -------------------------------------------------------------------------

def replay(in_bag, out_bag=None, *, settings=None, topics=Topics(), storage=None, csv=None,
           plot=None, progress=False, chunk=CHUNK, batch=True):
    """
    Replay a bag through the node's pipeline with batched solves.

    Parameters
    ----------
    in_bag : str or pathlib.Path
        rosbag2 bag: a directory with ``metadata.yaml`` (sqlite3 or mcap), or
        one ``.mcap`` / ``.db3`` file.
    out_bag : str or pathlib.Path, optional
        Bag directory to create with the node's outputs; must not exist.
    settings : Settings, optional
        Node parameters (default: the node's defaults).
    topics : Topics
        Input and output topic names (default: the node's).
    storage : {'mcap', 'sqlite3'}, optional
        Storage of ``out_bag``; default: that of ``in_bag``.
    csv, plot : str or pathlib.Path, optional
        Also write the per-pair table (CSV) and the plot (PNG) there.
    progress : bool
        Draw a progress bar on stderr.
    chunk : int
        Messages per batched solve.
    batch : bool
        False: let the pipeline solve every pair on its own (single-grasp
        solves, as the live node); for comparisons and benchmarks.

    Returns
    -------
    ReplaySummary

    Raises
    ------
    ReplayError
        Missing or corrupt bag, missing topic, unexpected type, empty bag,
        existing output path. Nothing is left at the output paths then.

    """
    t_start = time.perf_counter()
    settings = Settings() if settings is None else settings
    reason = settings.validate()
    if reason:
        raise ReplayError(f'bad parameters: {reason}')
    if storage is not None and storage not in STORAGES:
        raise ReplayError(f'storage must be one of {", ".join(STORAGES)}, got {storage!r}')
    summary = ReplaySummary(in_bag=str(in_bag), out_bag=None if out_bag is None else str(out_bag),
                            csv=None if csv is None else str(csv),
                            plot=None if plot is None else str(plot))
    with _AtomicOutputs([out_bag, csv, plot]) as outputs:
        reader = open_bag(in_bag)
        try:
            _run(reader, summary, outputs, settings, topics, storage, csv, plot, progress,
                 int(chunk), batch)
        finally:
            try:
                reader.close()
            except Exception:  # a reader that failed half-way may not close cleanly
                pass
        outputs.commit()
    summary.seconds = time.perf_counter() - t_start
    return summary


def _run(reader, summary, outputs, settings, topics, storage, csv, plot, progress, chunk,
         batch):
    contacts_type = CONTACTS_MSGTYPES[settings.contacts_type]
    other = 'point_cloud2' if settings.contacts_type == 'pose_array' else 'pose_array'
    c_conns = _find_connection(
        reader, topics.resolved('contacts'), contacts_type, 'contacts',
        hint=f' (contacts_type {settings.contacts_type}; use --contacts-type {other} for '
             f'{CONTACTS_MSGTYPES[other]})')
    w_conns = _find_connection(reader, topics.resolved('external_wrench'), WRENCH_MSGTYPE,
                               'external_wrench')
    conns = c_conns + w_conns
    total = sum(c.msgcount for c in conns)
    if total == 0:
        raise ReplayError(f'input bag {summary.in_bag} has no messages on '
                          f'{topics.resolved("contacts")} and '
                          f'{topics.resolved("external_wrench")}')
    summary.ignored_messages = max(reader.message_count - total, 0)
    c_ids = {c.id for c in c_conns}

    ts = _typestore()
    out_storage = storage or storage_of(summary.in_bag)
    summary.storage = out_storage if summary.out_bag else None
    writer = None
    if summary.out_bag:
        out_topics = [(topics.resolved('normal_forces'), NORMAL_FORCES_MSGTYPE)]
        out_topics += [(topics.friction(i), WRENCH_MSGTYPE) for i in range(3)]
        writer = _OutputBag(outputs.path(summary.out_bag), out_storage, out_topics)
    try:
        encoder = _Encoder(ts, settings.joint_names)
        # required_mu is a second solve and not an output of the node: compute it for
        # the batch only when the table or the plot shows it.
        answers = _BatchAnswers(settings, required_mu=csv is not None or plot is not None)
        pipeline = _ReplayPipeline(settings, answers) if batch else Pipeline(settings)
        series = _Series() if (csv is not None or plot is not None) else None
        bar = Progress(total, progress)
        buf_kind, buf_msg, buf_raw, buf_t = [], [], [], []
        done = 0
        t0_ns = None

        def flush():
            nonlocal done
            if batch:
                answers.prepare(buf_kind, buf_msg, buf_raw)
            answered = []
            for k, (kind, msg) in enumerate(zip(buf_kind, buf_msg)):
                answers.current = k
                if kind == CONTACTS:
                    outcome = pipeline.on_contacts(msg)
                else:
                    outcome = pipeline.on_wrench(msg)
                answers.current = -1
                if series is not None and outcome.kind != 'waiting':
                    series.add(buf_t[k], outcome)
                if outcome.publish:
                    answered.append((buf_t[k], outcome.result))
                    if writer is not None and len(answered) >= WRITE_BATCH:
                        summary.written_messages += writer.write(*_encode(encoder, answered))
                        answered.clear()
            if writer is not None and answered:
                summary.written_messages += writer.write(*_encode(encoder, answered))
            done += len(buf_kind)
            bar.update(done)
            for buf in (buf_kind, buf_msg, buf_raw, buf_t):
                buf.clear()

        header_type = ts.types['std_msgs/msg/Header']
        time_type = ts.types['builtin_interfaces/msg/Time']
        previous = {}   # connection id -> (payload after the stamp, message)
        messages = reader.messages(conns)
        try:
            while True:
                try:
                    conn, t_ns, raw = next(messages)
                except StopIteration:
                    break
                except Exception as exc:  # storage-level corruption found while reading
                    raise ReplayError(f'input bag {summary.in_bag} cannot be read (corrupt?): '
                                      f'{_why(exc)}') from None
                if t0_ns is None:
                    t0_ns = t_ns
                try:
                    # Contacts often repeat but for the stamp: reuse the decoded body.
                    payload = bytes(raw[12:]) if conn.id in c_ids else None
                    prev = previous.get(conn.id)
                    if prev is not None and prev[0] == payload and raw[:4] == b'\x00\x01\x00\x00':
                        sec = int.from_bytes(raw[4:8], 'little', signed=True)
                        nanosec = int.from_bytes(raw[8:12], 'little')
                        msg = replace(prev[1], header=header_type(
                            stamp=time_type(sec=sec, nanosec=nanosec),
                            frame_id=prev[1].header.frame_id))
                    else:
                        msg = ts.deserialize_cdr(raw, conn.msgtype)
                        if payload is not None:
                            previous[conn.id] = (payload, msg)
                except Exception as exc:
                    raise ReplayError(
                        f'input bag {summary.in_bag}: message {done + len(buf_kind) + 1} on '
                        f'{conn.topic} cannot be decoded as {conn.msgtype} (corrupt?): '
                        f'{_why(exc)}') from None
                buf_kind.append(CONTACTS if conn.id in c_ids else EXTERNAL_WRENCH)
                buf_msg.append(msg)
                buf_raw.append(raw)
                buf_t.append(t_ns)
                if len(buf_kind) >= chunk:
                    flush()
            if buf_kind:
                flush()
        finally:
            bar.close(done)
        if done == 0:
            raise ReplayError(f'input bag {summary.in_bag} has no messages on the input topics')
        counters = pipeline.counters.as_dict()
        summary.counters = counters
        summary.messages = done
        summary.contacts_messages = counters['received_contacts']
        summary.wrench_messages = counters['received_wrench']
        summary.batched, summary.single = answers.batched, answers.single
        if not batch:
            summary.single = counters['answered'] + counters['infeasible']
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    if writer is not None:
        writer.close()
    if csv is not None:
        series.write_csv(outputs.path(csv), t0_ns)
    if plot is not None:
        title = f'{Path(summary.in_bag).name}: {summary.pairs} pairs, ' \
                f'{summary.infeasible} infeasible'
        series.plot(outputs.path(plot), t0_ns, settings.mu, title)


def _encode(encoder, answered):
    """Return ``(receive times, [normal_forces, finger 1, 2, 3 bytes])`` for the answers."""
    t = [a[0] for a in answered]
    forces = np.array([a[1].normal_forces for a in answered], dtype=float)
    wrenches = np.array([a[1].friction_wrenches for a in answered], dtype=float)
    stamps = np.array([a[1].stamp_ns for a in answered], dtype=np.int64)
    frames = [a[1].frame_id for a in answered]
    per_finger = [[None] * len(answered) for _ in range(3)]
    for frame in sorted(set(frames)):
        sel = [k for k, f in enumerate(frames) if f == frame]
        for i in range(3):
            raws = encoder.wrench_stamped(stamps[sel], frame, wrenches[sel, i])
            for k, raw in zip(sel, raws):
                per_finger[i][k] = raw
    return t, [encoder.normal_forces(forces)] + per_finger


def _write_records(writer, conns, t, columns):
    """Write ``columns[j][k]`` on ``conns[j]`` at ``t[k]``, message by message."""
    write = writer.write
    for k, t_ns in enumerate(t):
        for conn, column in zip(conns, columns):
            write(conn, t_ns, column[k])


def _open_writer(path, storage, topics):
    from rosbags.rosbag2 import StoragePlugin, Writer
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    writer.open()
    ts = _typestore()
    return writer, [writer.add_connection(topic, msgtype, typestore=ts)
                    for topic, msgtype in topics]


class _OutputBag:
    """The output bag: a rosbags Writer with the node's output connections."""

    def __init__(self, path, storage, topics):
        self._writer, self._conns = _open_writer(path, storage, topics)

    def write(self, t, columns):
        """Write one batch (see :func:`_write_records`); return the number of messages."""
        _write_records(self._writer, self._conns, t, columns)
        return len(t) * len(columns)

    def close(self):
        """Finish the bag (writes metadata.yaml)."""
        self._writer.close()

    def abort(self):
        """Stop writing; the caller removes the partial bag."""
        try:
            self._writer.close()
        except Exception:  # a half-written bag may not close cleanly
            pass


def read_outputs(path, topics=Topics()):
    """
    Read a replay's (or a recording of the node's) outputs back as arrays.

    Returns
    -------
    dict
        ``'time_ns'`` receive times ``(n,)`` of ``normal_forces``, ``'normal_forces'``
        ``(n, 3)``; ``'friction_stamp_ns'`` ``(m,)`` and ``'friction_wrenches'``
        ``(m, 3, 6)`` (finger ``i`` from ``friction_wrench/finger_{i+1}``, matched by
        order of arrival), ``'frame_id'`` of the first friction wrench.

    """
    ts = _typestore()
    reader = open_bag(path)
    try:
        forces_t, forces = [], []
        per = [[] for _ in range(3)]
        names = {topics.friction(i): i for i in range(3)}
        frame = None
        for conn, t_ns, raw in reader.messages():
            if conn.topic == topics.resolved('normal_forces'):
                m = ts.deserialize_cdr(raw, conn.msgtype)
                forces_t.append(t_ns)
                forces.append(np.asarray(m.data, dtype=float))
            elif conn.topic in names:
                m = ts.deserialize_cdr(raw, conn.msgtype)
                f, q = m.wrench.force, m.wrench.torque
                stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                frame = frame if frame is not None else m.header.frame_id
                per[names[conn.topic]].append((stamp, (f.x, f.y, f.z, q.x, q.y, q.z)))
    finally:
        reader.close()
    m = min(len(p) for p in per)
    return {
        'time_ns': np.array(forces_t, dtype=np.int64),
        'normal_forces': np.array(forces, dtype=float).reshape(-1, 3),
        'friction_stamp_ns': np.array([per[0][k][0] for k in range(m)], dtype=np.int64),
        'friction_wrenches': np.array([[per[i][k][1] for i in range(3)] for k in range(m)],
                                      dtype=float).reshape(-1, 3, 6),
        'frame_id': frame,
    }
