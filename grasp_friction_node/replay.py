"""
Offline replay: read a rosbag2 bag, solve every pair as the node would, write a bag.

``grasp-friction replay IN_BAG -o OUT_BAG`` (see :mod:`grasp_friction_node.cli`)
calls :func:`replay`. The bag is read and written with the pure-Python
``rosbags`` library (sqlite3 and mcap storage), so no ROS install is needed.

How the replay stays equal to the live node
-------------------------------------------
The input messages are taken in the bag's receive-time order and handled by
the node's own rules, the :class:`~grasp_friction_node.pipeline.Pipeline`
(parsing by :mod:`~grasp_friction_node.messages`, latest-of-each pairing, stamp
tolerance, frame check, basis reuse, infeasible policy, never-NaN). Three
things are done in bulk, chunk by chunk (:data:`CHUNK` messages):

- **Decoding.** The header (stamp, frame) of every message and the six doubles
  of a ``WrenchStamped`` are read from the CDR bytes with numpy
  (:func:`decode_wrench_stamped`, :func:`header_stamp`); contacts that repeat
  the previous contacts but for the stamp are compared as bytes and not parsed
  again. A message without exactly the expected little-endian layout is
  deserialised by rosbags and handled by the pipeline.
- **Solving.** The pairs are predicted with the pipeline's pairing rule
  (:func:`pair_chunk`, equal to :func:`~grasp_friction_node.pipeline.pair_events`)
  and solved in one batched call of :func:`~grasp_friction_node.grip.optimal_batch`
  (the batched solve without its infeasible members' work). Only optimal batched
  answers are used; an infeasible pair's best effort can depend on the warm start
  (to about 1e-5 N where the least-bad forces are not unique), so the pipeline
  solves those pairs itself, as the node.
- **The fast path** (:class:`_Replayer`). A message whose outcome is certain
  from its bytes and the latest message of each kind does not go through the
  pipeline: a wrench the node accepts (finite, valid stamp) in the frame of
  usable latest contacts, or contacts repeating the latest usable ones (same
  bytes after the stamp) with a usable wrench in their frame. It is ``stale``, or
  ``answered`` with the optimal batched answer when its geometry is the grasp
  the pipeline built for those contacts (to 1e-12). Every other message goes to
  the pipeline, which is first told the latest message of the other kind if
  that went past it (no solve, counters restored). The pipeline's state is a
  function of the latest message of each kind, so its outcomes are the node's.

A wrong prediction therefore costs speed, never correctness; the tests compare
the replay with the live node (real rclpy) and with the pipeline fed every
message, on streams with every kind of event. :class:`ReplaySummary` counts
answers from the batch and the pipeline's own solves.

Outputs are serialised by patching a template serialised by rosbags (checked
byte for byte at start-up) and appended to rosbags' mcap or sqlite3 writer in
batches, with the same records, chunks and indexes as ``Writer.write`` message
by message (tested byte for byte).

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

from collections import defaultdict
from dataclasses import dataclass, field, fields, replace
from io import BytesIO
from itertools import islice
import math
import os
from pathlib import Path
import reprlib
import shutil
import struct
import sys
import tempfile
import time

import numpy as np

from .decomposition import Grasp, GraspStatus
from .grip import LOAD_MAX, optimal_batch
from .messages import build_header, build_normal_forces, build_wrench_stamped
from .messages import contacts_from_point_cloud2, contacts_from_pose_array
from .messages import MessageTypes, normal_forces_layout
from .pipeline import ANSWERED, CONTACTS, EXTERNAL_WRENCH, INFEASIBLE, OUTCOMES, STALE
from .pipeline import PARAMETER_SPECS, Pipeline, Settings

#: ROS message type of the contacts topic for each ``contacts_type``.
CONTACTS_MSGTYPES = {'pose_array': 'geometry_msgs/msg/PoseArray',
                     'point_cloud2': 'sensor_msgs/msg/PointCloud2'}
WRENCH_MSGTYPE = 'geometry_msgs/msg/WrenchStamped'
NORMAL_FORCES_MSGTYPE = 'std_msgs/msg/Float64MultiArray'
#: Bag storage plugins, by the name used on the command line.
STORAGES = ('mcap', 'sqlite3')
#: Messages fed to the pipeline per batched solve.
CHUNK = 32768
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
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ReplayError(f'cannot read parameters file {path}: {exc.strerror}') from None
    except UnicodeDecodeError as exc:
        raise ReplayError(f'parameters file {path} is not UTF-8 text ({exc.reason} at byte '
                          f'{exc.start})') from None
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


def _valid_loads(values):
    """Say which wrench rows ``(..., 6)`` the node accepts: finite, within ``LOAD_MAX``."""
    return (np.abs(values) <= LOAD_MAX).all(axis=-1)         # (NaN fails it)


_ROS_TYPE_OF = {bool: 'BOOL', int: 'INTEGER', float: 'DOUBLE', str: 'STRING'}
_ROS_KIND = {'double': 'DOUBLE', 'integer': 'INTEGER', 'bool': 'BOOL', 'string': 'STRING'}


def _ros_type_reason(name, value):
    """
    Why the node refuses ``value`` for parameter ``name`` from a params file ('' if not).

    rcl types each YAML value (a list must hold one type) and rclpy refuses a value whose
    type is not the parameter's (``friction_coefficient`` alone is dynamically typed): the
    node then exits with this reason, so the replay does too. Ranges and lengths are
    :meth:`Settings.validate`'s.
    """
    spec = PARAMETER_SPECS.get(name)
    if spec is None:
        return ''
    if isinstance(value, list) and len({type(v) for v in value}) > 1:
        return (f'{name}: {value!r} mixes types, which the parameter file parser refuses '
                '(write 1.0, not 1, beside other doubles)')
    want = _ROS_KIND.get(spec.kind)
    got = _ROS_TYPE_OF.get(type(value), type(value).__name__)
    shown = reprlib.repr(value)
    if want is not None and got != want:
        small = got == 'INTEGER' and abs(value) < 1e15
        hint = f' (write {value}.0)' if want == 'DOUBLE' and small else ''
        return f'{name} is {shown} of type {got}, the node expects type {want}{hint}'
    names = isinstance(value, list) and all(type(v) is str for v in value)
    if spec.kind == 'string_array' and not names:
        return f'{name} is {shown}, the node expects type STRING_ARRAY'
    return ''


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
        for name, value in values.items():
            reason = _ros_type_reason(name, value)
            if reason:
                raise ReplayError(f'bad parameters (from {params_file}): {reason}')
    values.update(overrides or {})
    try:
        return Settings.from_mapping(values)
    except ValueError as exc:
        where = f' (from {params_file})' if params_file is not None else ''
        raise ReplayError(f'bad parameters{where}: {exc}') from None


# -- bag access -------------------------------------------------------------------------

_TYPESTORES = []


def _typestore():
    """Return the ROS 2 Jazzy typestore (one per process: it compiles its codecs once)."""
    if not _TYPESTORES:
        from rosbags.typesys import get_typestore, Stores
        _TYPESTORES.append(get_typestore(Stores.ROS2_JAZZY))
    return _TYPESTORES[0]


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


# -- fast decoding of the inputs --------------------------------------------------------
#
# The replay reads the two input types' fixed CDR layouts directly (rosbags'
# deserialize_cdr builds a dataclass per message, in Python): the header's stamp and
# frame of every message, and the six doubles of a WrenchStamped. Anything that does not
# have exactly the expected little-endian layout is deserialised by rosbags instead.

#: Encapsulation header of a little-endian plain CDR message (rosbags and Fast-CDR).
CDR_LE = b'\x00\x01\x00\x00'


def _align8(n):
    return (n + 7) & ~7


@dataclass
class DecodedWrenches:
    """
    ``geometry_msgs/WrenchStamped`` messages read from their CDR bytes, as arrays.

    ``decoded[k]`` says message ``k`` had exactly the little-endian layout (header,
    NUL-terminated UTF-8 frame, the six doubles, nothing after); only then are its
    ``sec``, ``nanosec``, ``frames[k]`` and ``values[k]`` set (else 0, None, NaN).
    ``valid[k]``: decoded, finite, within ``LOAD_MAX`` and ``nanosec < 1e9`` (what the
    node accepts).
    """

    decoded: np.ndarray
    sec: np.ndarray
    nanosec: np.ndarray
    frames: list
    values: np.ndarray

    @property
    def valid(self):
        """Say which messages the node accepts (decoded, finite loads, ``nanosec`` < 1e9)."""
        return self.decoded & _valid_loads(self.values) & (self.nanosec < 1_000_000_000)

    @property
    def stamp_ns(self):
        """``header.stamp`` in integer nanoseconds (0 where not decoded)."""
        return self.sec * 1_000_000_000 + self.nanosec


def decode_wrench_stamped(raws):
    """
    Read serialised ``geometry_msgs/WrenchStamped`` messages (CDR bytes) as arrays.

    Messages of one size are read together through a ``(n, size)`` byte view. The
    layout after the 4-byte encapsulation header: ``sec`` (int32), ``nanosec``
    (uint32), the frame's length ``L`` (uint32, counting the NUL) and bytes, padding to
    8, six float64 (force, torque); all little-endian.

    Returns
    -------
    DecodedWrenches

    """
    n = len(raws)
    out = DecodedWrenches(np.zeros(n, bool), np.zeros(n, np.int64), np.zeros(n, np.int64),
                          [None] * n, np.full((n, 6), np.nan))
    groups = {}
    for k, raw in enumerate(raws):
        groups.setdefault(len(raw), []).append(k)
    for size, idx in groups.items():
        if size < 4 + 16 + 48:
            continue
        idx = np.asarray(idx)
        buf = np.frombuffer(b''.join([raws[k] for k in idx]), np.uint8).reshape(-1, size)
        strlen = np.ascontiguousarray(buf[:, 12:16]).view('<u4').ravel().astype(np.int64)
        good = (buf[:, :4] == np.frombuffer(CDR_LE, np.uint8)).all(axis=1) & (strlen >= 1) & (
            4 + ((12 + strlen + 7) & ~7) + 48 == size)
        for length in np.unique(strlen[good]).tolist():
            rows = np.flatnonzero(good & (strlen == length))
            sub = buf[rows]
            rows = rows[sub[:, 15 + length] == 0]           # the terminating NUL
            sub = buf[rows]
            if not len(rows):
                continue
            names = sub[:, 16:15 + length]
            if (names == names[0]).all():
                frame_of = [bytes(names[0])] * len(rows)
            else:
                frame_of = [bytes(r) for r in names]
            texts = {}
            for b in set(frame_of):
                try:
                    texts[b] = b.decode()
                except UnicodeDecodeError:
                    texts[b] = None                       # rosbags decides (and fails)
            keep = np.array([texts[b] is not None for b in frame_of])
            at = 4 + _align8(12 + length)
            ks = idx[rows[keep]]
            out.decoded[ks] = True
            out.sec[ks] = np.ascontiguousarray(sub[keep, 4:8]).view('<i4').ravel()
            out.nanosec[ks] = np.ascontiguousarray(sub[keep, 8:12]).view('<u4').ravel()
            out.values[ks] = np.ascontiguousarray(sub[keep, at:at + 48]).view('<f8')
            for k, b in zip(ks.tolist(), [b for b, g in zip(frame_of, keep) if g]):
                out.frames[k] = texts[b]
    return out


def header_stamp(raw):
    """Return ``(sec, nanosec)`` of a little-endian CDR message with a Header, or None."""
    if len(raw) < 16 or bytes(raw[:4]) != CDR_LE:
        return None
    return (int.from_bytes(raw[4:8], 'little', signed=True),
            int.from_bytes(raw[8:12], 'little'))


# -- fast serialisation of the outputs --------------------------------------------------

class _Encoder:
    """
    Serialise the replay's output messages, many at once.

    A template message is built with the node's builders
    (:func:`~grasp_friction_node.messages.build_wrench_stamped`,
    :func:`~grasp_friction_node.messages.build_normal_forces`) and serialised by
    rosbags; a batch is that template with its stamp and float64 fields
    overwritten in place, as rows of a ``(n, size)`` byte array. The template is
    checked once against a direct serialisation of sentinel values; if the layout
    is not the expected one, every message is serialised one by one instead (a list
    of bytes).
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
        if template[:4] != CDR_LE:  # little-endian CDR only
            return None
        expect = serialize(sentinel)
        got = self._patch(template, count, [stamp_ns] if with_stamp else None,
                          sentinel[None, :]).tobytes()
        return template if got == expect else None

    def wrench_stamped(self, stamps_ns, frame_id, wrenches):
        """
        Return serialised ``WrenchStamped`` messages, one per row of ``wrenches (n, 6)``.

        A ``(n, size)`` uint8 array, or (if the template check failed) a list of bytes.
        """
        if frame_id not in self._wrench_templates:
            stamp = 1_234_567_890_123_456_789
            self._wrench_templates[frame_id] = self._checked(
                lambda values: self._serialize_wrench(stamp, frame_id, values), 6,
                with_stamp=True, stamp_ns=stamp)
        template = self._wrench_templates[frame_id]
        if template is None:
            return [self._serialize_wrench(s, frame_id, w) for s, w in zip(stamps_ns, wrenches)]
        return self._patch(template, 6, stamps_ns, wrenches)

    def normal_forces(self, forces):
        """Return serialised ``Float64MultiArray`` messages, one per row of ``forces (n, 3)``."""
        if self._forces_template is None:
            return [self._serialize_forces(f) for f in forces]
        return self._patch(self._forces_template, 3, None, forces)


def _split(rows):
    """Return the rows of a 2-D uint8 array (or a list of bytes) as a list of bytes."""
    if not isinstance(rows, np.ndarray):
        return list(rows)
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


def pair_chunk(is_contacts, stamps_ns, tolerance_ns, last_contacts=None, last_wrench=None):
    """
    Pair a chunk of messages with the node's rule, as arrays (:func:`pair_events`).

    Parameters
    ----------
    is_contacts : bool array (n,)
        Kind of each message, in arrival order.
    stamps_ns : int64 array (n,)
        Header stamps.
    tolerance_ns : int
        The stamp tolerance.
    last_contacts, last_wrench : int or None
        Stamps of the latest message of each kind before the chunk (None: none yet).

    Returns
    -------
    contacts_index, wrench_index : int arrays (n,)
        Latest message of each kind at each message (-1: the one before the chunk,
        -2: none yet).
    answered : bool array (n,)
        The pair is to be solved (else waiting or stale).
    waiting : bool array (n,)
        A kind has not been received yet.
    stamp_ns : int64 array (n,)
        The newer of the two stamps (the outputs' stamp).

    """
    is_contacts = np.asarray(is_contacts, bool)
    stamps = np.asarray(stamps_ns, np.int64)
    n = len(stamps)
    idx = np.arange(n)
    ci = np.maximum.accumulate(np.where(is_contacts, idx, -1)) if n else idx
    wi = np.maximum.accumulate(np.where(is_contacts, -1, idx)) if n else idx
    if last_contacts is None:
        ci = np.where(ci < 0, -2, ci)
    if last_wrench is None:
        wi = np.where(wi < 0, -2, wi)
    ext = np.concatenate([stamps, [last_contacts or 0, last_wrench or 0]]).astype(np.int64)
    # index -1 reads the carried stamp; -2 (none) reads 0 and is masked by ``waiting``
    c_st = np.where(ci == -1, ext[n], ext[np.where(ci >= 0, ci, n)])
    w_st = np.where(wi == -1, ext[n + 1], ext[np.where(wi >= 0, wi, n + 1)])
    waiting = (ci == -2) | (wi == -2)
    answered = ~waiting & ((c_st == 0) | (np.abs(c_st - w_st) <= tolerance_ns))
    return ci, wi, answered, waiting, np.maximum(c_st, w_st)


class _BatchAnswers:
    """
    Batched solves of the pairs of one chunk, for the fast path and for the pipeline.

    :meth:`solve` takes the predicted pairs of a chunk (contacts geometry and load
    of each) and solves them together. :meth:`answer` is called from inside the
    pipeline's solve (via :class:`_AnsweringGrasp`) and returns the batched result
    for the message being fed, or None if the request differs from the prediction.
    While :attr:`context` is set the pipeline is only being told the latest messages
    (see :class:`_Replayer`): its solves then get a placeholder and nothing is solved.
    """

    def __init__(self, settings, required_mu=True):
        self.settings = settings
        self._skip = () if required_mu else ('required_mu',)
        self.current = -1
        self.context = False
        #: (grasp, load) of the latest pair answered from the batch since that grasp's
        #: last own solve (see :meth:`_AnsweringGrasp.min_normal_forces`)
        self.last = None
        self.batched = 0
        self.single = 0
        self._sign = 1.0 if settings.normals_point_into_object else -1.0
        self._parse = (contacts_from_point_cloud2 if settings.contacts_type == 'point_cloud2'
                       else contacts_from_pose_array)
        self._geometry = {}
        self._next_id = 0
        self._candidate = np.zeros(0, np.int64)
        self.candidates = []
        self.loads = np.zeros((0, 6))
        self._kw = (settings.safety_factor, settings.min_normal_force,
                    settings.max_normal_force, settings.objective)
        self._mu = settings.mu
        self._mu_bytes = self._mu.tobytes()
        self._checked = {}
        self.n = 0

    def geometry(self, msg, payload):
        """
        Return ``(geometry id, points, normals)`` of a contacts message, or None.

        ``payload`` (the CDR bytes after the stamp) is the cache key: contacts that
        repeat but for the stamp are parsed once. None: the node will not use them.
        """
        hit = self._geometry.get(payload)
        if hit is None:
            if len(self._geometry) >= 4096:
                self._geometry.clear()
            try:
                c = self._parse(msg)
                hit = (self._next_id, c.points, c.normals * self._sign)
                self._next_id += 1
            except Exception:  # the pipeline will find it unusable and not ask
                hit = False
            self._geometry[payload] = hit
        return hit or None

    def solve(self, candidate, geo_ids, points, normals, loads):
        """
        Batch-solve the predicted pairs of a chunk.

        ``candidate[k]`` is the pair index of message ``k`` (-1: none); pair ``j`` has
        the geometry ``geo_ids[j]`` (``points[j]``, ``normals[j]``, shape (3, 3)) and
        the load ``loads[j]``. Pairs whose load is not finite or whose grasp is not OK
        are dropped (``candidate`` -1).
        """
        candidate = np.asarray(candidate, np.int64)
        loads = np.asarray(loads, dtype=float).reshape(-1, 6)
        geo_ids = np.asarray(geo_ids, np.int64)
        n = len(loads)
        grasp = None
        if n:
            grasp = Grasp(points, normals)
            # The pipeline refuses wrenches it cannot solve (non-finite, beyond LOAD_MAX)
            # and grasps that are not OK: keep them out of the batch (the batched solver
            # raises for such a load).
            keep = _valid_loads(loads) & (grasp.status == GraspStatus.OK)
            if not keep.all():
                keep = np.flatnonzero(keep)
                renumber = np.full(n, -1)
                renumber[keep] = np.arange(len(keep))
                candidate = np.where(candidate >= 0, renumber[np.maximum(candidate, 0)], -1)
                points, normals = points[keep], normals[keep]
                loads, geo_ids = loads[keep], geo_ids[keep]
                n = len(keep)
                grasp = Grasp(points, normals) if n else None
        self._candidate = candidate
        self.n = n
        self._checked = {}
        self._seqs = None
        if n == 0:
            self.usable = np.zeros(0, bool)
            self.candidates = [-1] * len(candidate)
            self.geo_ids = []
            self.loads = np.zeros((0, 6))
            return
        self.loads = loads
        self.geo_ids = geo_ids.tolist()
        self._points = grasp.points
        self._normals = grasp.normals
        with np.errstate(all='ignore'):
            self.result = optimal_batch(
                grasp, loads, self._mu, safety_factor=self._kw[0], min_force=self._kw[1],
                max_force=self._kw[2], objective=self._kw[3])
        self.normal_forces = np.asarray(self.result.normal_forces, dtype=float)
        self.friction_wrenches = np.asarray(self.result.friction_wrenches, dtype=float)
        # Only optimal answers are used (optimal_batch leaves the others unsolved): an
        # infeasible pair's best effort is the node's warm-started single solve, so the
        # pipeline solves those pairs itself, as the node.
        self.usable = ((np.atleast_1d(self.result.status) == 'optimal')
                       & np.isfinite(self.normal_forces).all(axis=1)
                       & np.isfinite(self.friction_wrenches).all(axis=(1, 2)))
        #: per message of the chunk: its usable pair index, or -1
        self.candidates = np.where(candidate >= 0, np.where(
            self.usable[np.maximum(candidate, 0)], candidate, -1), -1).tolist()

    def candidate(self, k):
        """Return the pair index of message ``k`` of the chunk if it is usable, else -1."""
        return self.candidates[k] if 0 <= k < len(self.candidates) else -1

    def member(self, j):
        """Return member ``j`` of the batched result (``GripResult`` attribute names)."""
        if self._seqs is None:
            self._names, self._seqs = _rows(self.result, self.n, self._skip)
        return _Answer(self._names, [seq[j] for seq in self._seqs])

    def matches(self, grasp, j):
        """Say whether pair ``j``'s geometry is ``grasp``'s (to ``GEOMETRY_MATCH``)."""
        key = (id(grasp), self.geo_ids[j])
        hit = self._checked.get(key)
        if hit is None or hit[0] is not grasp:
            scale = max(float(np.abs(self._points[j]).max()), 1e-300)
            ok = bool(np.abs(grasp.points - self._points[j]).max() <= GEOMETRY_MATCH * scale
                      and np.abs(grasp.normals - self._normals[j]).max() <= GEOMETRY_MATCH)
            hit = (grasp, ok)
            self._checked[key] = hit
        return hit[1]

    def answer(self, grasp, load, mu, kwargs):
        """Return the batched ``GripResult`` for the message being fed, or None."""
        j = self.candidate(self.current)
        if j < 0:
            return None
        if (kwargs.get('safety_factor'), kwargs.get('min_force'), kwargs.get('max_force'),
                kwargs.get('objective')) != self._kw:
            return None
        if (np.asarray(mu, dtype=float).tobytes() != self._mu_bytes
                or np.asarray(load, dtype=float).tobytes() != self.loads[j].tobytes()):
            return None
        if not self.matches(grasp, j):
            return None
        return self.member(j)


class _Placeholder:
    """What a solve returns while the pipeline is only told the latest messages."""

    status = 'optimal'
    best_effort = False
    warm_start = None
    normal_forces = friction_wrenches = slip_margin = friction_use = np.full(3, np.nan)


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
        if self._answers.context:
            return _Placeholder()
        result = self._answers.answer(self, load, mu, kwargs)
        if result is None:
            self._answers.single += 1
            # Start where the node's solver would: from the previous pair's single solve
            # on this grasp. An optimal answer does not depend on it, but an infeasible
            # pair's best effort does, to about 1e-5 N (the least-bad set is thin). The
            # pipeline's own warm start is stale when the previous pairs were answered
            # from the batch; this grasp's last own solve carries the node's ratio warm
            # start (every infeasible pair is solved here), and the previous pair, if it
            # came from the batch, is solved again from it, as the node solved it.
            kwargs['warm_start'] = self._values.get('_warm')
            last = self._answers.last
            if last is not None and last[0] is self:
                prev = self._grasp.min_normal_forces(last[1], mu, **kwargs)
                kwargs['warm_start'] = getattr(prev, 'warm_start', None)
            self._answers.last = None
            result = self._grasp.min_normal_forces(load, mu, **kwargs)
            self._values['_warm'] = getattr(result, 'warm_start', None)
            return result
        self._answers.batched += 1
        self._answers.last = (self, load)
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

    Every rule is the base class's; the changes are that the grasp it builds is
    wrapped in :class:`_AnsweringGrasp`, and that after each contacts message it
    records whether those contacts are usable (:attr:`contacts_usable`) and the grasp
    built for them (:attr:`grasp`), which the replay's fast path relies on.
    """

    def __init__(self, settings, answers):
        super().__init__(_ReplaySettings.of(settings))
        self._answers = answers
        self.contacts_usable = False
        self.grasp = None

    def _set_contacts(self, contacts):
        super()._set_contacts(contacts)
        grasp = getattr(self, '_grasp', None)
        if grasp is not None and not isinstance(grasp, _AnsweringGrasp):
            self._grasp = _AnsweringGrasp(grasp, self._answers)

    def on_contacts(self, msg):
        """Take one contacts message; note whether the contacts are usable."""
        outcome = super().on_contacts(msg)
        latest = getattr(self, '_contacts', None)
        grasp = getattr(self, '_grasp', None)
        # Unknown internals read as unusable: the replay then feeds every message here.
        self.contacts_usable = (getattr(latest, 'error_kind', None) == ''
                                and getattr(latest, 'data', None) is not None
                                and isinstance(grasp, _AnsweringGrasp))
        self.grasp = grasp if self.contacts_usable else None
        return outcome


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


class _SeriesResult:
    """The fields of a :class:`~grasp_friction_node.pipeline.PairResult` the table uses."""

    __slots__ = ('stamp_ns', 'status', 'best_effort', 'policy', 'required_mu',
                 'normal_forces', 'friction_wrenches', 'friction_use', 'slip_margin')

    def __init__(self, stamp_ns, member):
        self.stamp_ns = stamp_ns
        self.status = str(member.status)
        self.best_effort = bool(member.best_effort)
        self.policy = 'solver'
        self.required_mu = float(member.required_mu)
        self.normal_forces = np.asarray(member.normal_forces, dtype=float)
        self.friction_wrenches = np.asarray(member.friction_wrenches, dtype=float)
        self.friction_use = np.asarray(member.friction_use, dtype=float)
        self.slip_margin = np.asarray(member.slip_margin, dtype=float)


class _Replayer:
    """
    Feed a bag's messages, chunk by chunk, to the node's pipeline, or past it.

    The fast path: a message whose outcome under the pipeline's rules is certain
    from its bytes and the latest message of each kind is not fed to the pipeline.
    That is a wrench (or contacts that repeat the latest contacts but for the stamp)
    that the node accepts, in the latest contacts' frame, with usable contacts and
    wrench on the other side: it is ``stale`` or, if paired, ``answered`` with the
    batched solve when that is optimal and its geometry is the pipeline's grasp's.
    Every other message is fed to the pipeline (which applies the node's rules and
    counts it); before that the pipeline is told the latest message of the other
    kind if that went past it (:attr:`_BatchAnswers.context`: no solve, and its
    counters are put back), so it sees the same latest-of-each as the node. The
    pipeline's state is a function of the latest message of each kind (the grasp of
    the latest contacts, reused while they repeat), so this is the node's outcome.
    """

    def __init__(self, settings, pipeline, answers, typestore, summary, series, batch,
                 progress=None):
        self.settings = settings
        self.progress = progress   # called with the messages done, now and then
        self.pipeline = pipeline
        self.answers = answers
        self.ts = typestore
        self.summary = summary
        self.series = series
        self.batch = batch
        self.tol = settings.stamp_tolerance_ns
        self.counts = dict.fromkeys(('received_contacts', 'received_wrench', ANSWERED, STALE),
                                    0)
        self.fast_answered = 0
        # the replay's view of the latest message of each kind
        self.c_usable = False      # the pipeline accepted the latest contacts
        self.c_frame = None
        self.c_payload = None      # their bytes after the stamp
        self.c_pending = None      # (connection, raw) if they went past the pipeline
        self.w_usable = False
        self.w_frame = None
        self.w_pending = None
        self.last_c = None         # (stamp, geometry entry) for the next chunk's pairing
        self.last_w = None         # (stamp, load values or None)
        self.done = 0

    # -- decoding ---------------------------------------------------------------------

    def _deserialize(self, k, conn, raw):
        try:
            return self.ts.deserialize_cdr(raw, conn.msgtype)
        except Exception as exc:
            raise ReplayError(
                f'input bag {self.summary.in_bag}: message {self.done + k + 1} on '
                f'{conn.topic} cannot be decoded as {conn.msgtype} (corrupt?): '
                f'{_why(exc)}') from None

    def process(self, is_c, conns, times, raws):
        """Replay one chunk; return its answers ``[(receive ns, source)]`` in order."""
        n = len(raws)
        is_c = np.array(is_c, bool)
        msgs = [None] * n
        frames = [None] * n
        stamps = np.zeros(n, np.int64)
        valid = np.zeros(n, bool)      # the node accepts the message on its own
        same = np.zeros(n, bool)       # contacts repeating the previous contacts' bytes
        # wrenches: the fixed layout, read together
        w_idx = np.flatnonzero(~is_c)
        w_list = w_idx.tolist()
        dec = decode_wrench_stamped([raws[k] for k in w_list])
        stamps[w_idx] = dec.stamp_ns
        w_valid = dec.valid
        valid[w_idx] = w_valid
        for k, frame in zip(w_list, dec.frames):
            frames[k] = frame
        for pos in np.flatnonzero(~dec.decoded).tolist():
            k = w_list[pos]
            msg = msgs[k] = self._deserialize(k, conns[k], raws[k])
            stamps[k] = int(msg.header.stamp.sec) * 1_000_000_000 + int(
                msg.header.stamp.nanosec)
        # the loads the batch may use: valid wrenches, then the latest of the last chunk
        table = np.where(w_valid[:, None], dec.values, np.nan)
        carry_w = self.last_w[1] if self.last_w is not None else None
        table = np.concatenate([table, [carry_w if carry_w is not None
                                        else np.full(6, np.nan)]])
        load_of = np.full(n, len(w_list), np.int64)
        load_of[w_idx] = np.arange(len(w_list))
        # contacts: one parse per distinct geometry
        entries = [self.last_c[1] if self.last_c is not None else None]
        geo_of = np.full(n, -1, np.int64)
        payload = self.c_payload
        current = 0 if entries[0] is not None else -1
        for k in np.flatnonzero(is_c).tolist():
            raw = raws[k]
            head = header_stamp(raw)
            body = bytes(raw[12:])
            if head is not None and body == payload:
                same[k] = True
                stamps[k] = head[0] * 1_000_000_000 + head[1]
                valid[k] = head[1] < 1_000_000_000
            else:
                msg = msgs[k] = self._deserialize(k, conns[k], raw)
                stamps[k] = int(msg.header.stamp.sec) * 1_000_000_000 + int(
                    msg.header.stamp.nanosec)
                entry = self.answers.geometry(msg, body) if head is not None else None
                current = -1
                if entry is not None:
                    current = len(entries)
                    entries.append(entry)
            payload = body if head is not None else None
            geo_of[k] = current

        ci, wi, answered, waiting, out_stamp = pair_chunk(
            is_c, stamps, self.tol, None if self.last_c is None else self.last_c[0],
            None if self.last_w is None else self.last_w[0])
        # the pairs to batch-solve: paired, with contacts the pipeline may accept
        gsel = np.where(ci >= 0, geo_of[np.maximum(ci, 0)], 0 if entries[0] else -1)
        lsel = load_of[np.maximum(wi, 0)]
        lsel = np.where(wi >= 0, lsel, len(w_list))
        want = np.flatnonzero(answered & (gsel >= 0)) if self.batch else np.zeros(0, int)
        candidate = np.full(n, -1, np.int64)
        candidate[want] = np.arange(len(want))
        g = gsel[want]
        good = [e if e is not None else (-1, np.full((3, 3), np.nan), np.full((3, 3), np.nan))
                for e in entries]
        geo_ids = np.array([e[0] for e in good], np.int64)[g]
        points = np.array([e[1] for e in good]).reshape(-1, 3, 3)[g]
        normals = np.array([e[2] for e in good]).reshape(-1, 3, 3)[g]
        self.answers.solve(candidate, geo_ids, points, normals, table[lsel[want]])
        if n and ci[-1] >= 0:
            self.last_c = (int(stamps[ci[-1]]), entries[geo_of[ci[-1]]]
                           if geo_of[ci[-1]] >= 0 else None)
        if n and wi[-1] >= 0:
            row = table[load_of[wi[-1]]]
            self.last_w = (int(stamps[wi[-1]]), row if _valid_loads(row) else None)
        return self._feed(is_c.tolist(), conns, times, raws, msgs, valid.tolist(), frames,
                          same.tolist(), answered, waiting, out_stamp)

    # -- the fast path and the pipeline -----------------------------------------------

    def _feed(self, is_c, conns, times, raws, msgs, valid, frames, same, answered, waiting,
              out_stamp):
        answers = self.answers
        pipeline = self.pipeline
        series = self.series
        counts = self.counts
        out = []
        answered = answered.tolist()
        waiting = waiting.tolist()
        fast_ok = self.batch
        candidates = answers.candidates
        geo_ids = answers.geo_ids
        loads = answers.loads
        matched = (None, -1, False)     # the last geometry check: (grasp, geometry, result)
        progress = self.progress
        for k in range(len(raws)):
            if not k & 63 and progress is not None:
                progress(self.done + k)
            if is_c[k]:
                counts_key = 'received_contacts'
                fast = (fast_ok and same[k] and valid[k] and self.c_usable and self.w_usable
                        and self.w_frame == self.c_frame and not waiting[k])
            else:
                counts_key = 'received_wrench'
                fast = fast_ok and valid[k] and self.c_usable and frames[k] == self.c_frame
            j = -1
            if fast and answered[k]:
                j = candidates[k]
                if j < 0:
                    fast = False
                else:
                    gid = geo_ids[j]
                    if matched[0] is not pipeline.grasp or matched[1] != gid:
                        matched = (pipeline.grasp, gid, answers.matches(pipeline.grasp, j))
                    fast = matched[2]
            if fast:
                counts[counts_key] += 1
                trigger = CONTACTS if is_c[k] else EXTERNAL_WRENCH
                if j >= 0:
                    counts[ANSWERED] += 1
                    self.fast_answered += 1
                    answers.last = (pipeline.grasp, loads[j])
                    stamp = int(out_stamp[k])
                    out.append((times[k], (j, stamp, self.c_frame)))
                    if series is not None:
                        series.rows.append((times[k], ANSWERED, trigger,
                                            _SeriesResult(stamp, answers.member(j))))
                else:
                    counts[STALE] += 1
                    if series is not None:
                        series.rows.append((times[k], STALE, trigger, None))
                if is_c[k]:
                    self.c_pending = (conns[k], raws[k])
                else:
                    self.w_usable = True
                    self.w_frame = frames[k]
                    self.w_pending = (conns[k], raws[k])
                continue
            # the pipeline: first the latest message of the other kind, if it went past
            other = self.w_pending if is_c[k] else self.c_pending
            if other is not None:
                self._tell(other)
            msg = msgs[k]
            if msg is None:
                msg = self._deserialize(k, conns[k], raws[k])
            answers.current = k
            if is_c[k]:
                outcome = pipeline.on_contacts(msg)
                self.c_usable = self.batch and pipeline.contacts_usable
                self.c_frame = msg.header.frame_id
                self.c_payload = bytes(raws[k][12:]) if header_stamp(raws[k]) else None
                self.c_pending = None
                self.w_pending = None
            else:
                outcome = pipeline.on_wrench(msg)
                self.w_usable = valid[k]
                self.w_frame = msg.header.frame_id
                self.w_pending = None
                self.c_pending = None
            answers.current = -1
            if series is not None and outcome.kind != 'waiting':
                series.add(times[k], outcome)
            if outcome.publish:
                out.append((times[k], outcome.result))
        self.done += len(raws)
        return out

    def _tell(self, pending):
        """Give the pipeline a message that went past it; undo the counting."""
        conn, raw = pending
        pipeline = self.pipeline
        counters = replace(pipeline.counters)
        last = pipeline.last_outcome, pipeline.last_result
        msg = self.ts.deserialize_cdr(raw, conn.msgtype)  # it decoded before
        self.answers.context = True
        try:
            if conn.msgtype == WRENCH_MSGTYPE:
                pipeline.on_wrench(msg)
            else:
                pipeline.on_contacts(msg)
        finally:
            self.answers.context = False
        pipeline.counters = counters
        pipeline.last_outcome, pipeline.last_result = last

    def counters(self):
        """Return the pipeline's counters plus those of the fast path."""
        c = self.pipeline.counters.as_dict()
        for key, value in self.counts.items():
            c[key] += value
        return c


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
        replayer = _Replayer(settings, pipeline, answers, ts, summary, series, batch,
                             bar.update if progress else None)
        t0_ns = None
        messages = iter(reader.messages(conns))
        try:
            while True:
                try:
                    records = list(islice(messages, chunk))
                except Exception as exc:  # storage-level corruption found while reading
                    raise ReplayError(f'input bag {summary.in_bag} cannot be read (corrupt?): '
                                      f'{_why(exc)}') from None
                if not records:
                    break
                chunk_conns, chunk_t, chunk_raws = zip(*records)
                if t0_ns is None:
                    t0_ns = chunk_t[0]
                answered = replayer.process([c.id in c_ids for c in chunk_conns],
                                            chunk_conns, chunk_t, chunk_raws)
                if writer is not None and answered:
                    summary.written_messages += writer.write(
                        *_encode(encoder, answers, answered))
                bar.update(replayer.done)
        finally:
            bar.close(replayer.done)
        if replayer.done == 0:
            raise ReplayError(f'input bag {summary.in_bag} has no messages on the input topics')
        counters = replayer.counters()
        summary.counters = counters
        summary.messages = replayer.done
        summary.contacts_messages = counters['received_contacts']
        summary.wrench_messages = counters['received_wrench']
        summary.batched = answers.batched + replayer.fast_answered
        summary.single = answers.single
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


def _encode(encoder, answers, answered):
    """
    Return ``(receive times, [normal_forces, finger 1, 2, 3])`` serialised.

    ``answered`` holds ``(receive ns, source)``: a ``PairResult`` of the pipeline, or
    ``(j, stamp ns, frame)`` for member ``j`` of the chunk's batch. Each column is a
    ``(n, size)`` byte array (one frame) or a list of bytes.
    """
    n = len(answered)
    t = [a[0] for a in answered]
    forces = np.empty((n, 3))
    wrenches = np.empty((n, 3, 6))
    stamps = np.empty(n, np.int64)
    frames = [None] * n
    fast_k, fast_j = [], []
    for k, (_, src) in enumerate(answered):
        if type(src) is tuple:
            fast_k.append(k)
            fast_j.append(src[0])
            stamps[k] = src[1]
            frames[k] = src[2]
        else:
            forces[k] = src.normal_forces
            wrenches[k] = src.friction_wrenches
            stamps[k] = src.stamp_ns
            frames[k] = src.frame_id
    if fast_k:
        forces[fast_k] = answers.normal_forces[fast_j]
        wrenches[fast_k] = answers.friction_wrenches[fast_j]
    distinct = set(frames)
    if len(distinct) == 1:
        frame = frames[0]
        return t, [encoder.normal_forces(forces)] + [
            encoder.wrench_stamped(stamps, frame, wrenches[:, i]) for i in range(3)]
    per_finger = [[None] * n for _ in range(3)]
    for frame in sorted(distinct):
        sel = [k for k, f in enumerate(frames) if f == frame]
        for i in range(3):
            raws = _split(encoder.wrench_stamped(stamps[sel], frame, wrenches[sel, i]))
            for k, raw in zip(sel, raws):
                per_finger[i][k] = raw
    return t, [encoder.normal_forces(forces)] + per_finger


def _write_records(writer, conns, t, columns):
    """Write ``columns[j][k]`` on ``conns[j]`` at ``t[k]``, message by message."""
    write = writer.write
    columns = [_split(c) for c in columns]
    for k, t_ns in enumerate(t):
        for conn, column in zip(conns, columns):
            write(conn, t_ns, column[k])


#: The message record of an mcap file (opcode 0x05): opcode, record length, channel id,
#: sequence, log time, publish time, then the data.
_MCAP_MESSAGE = struct.Struct('<BQHIQQ')
#: rosbags' mcap writer closes a chunk after the message that takes it past this size.
_MCAP_CHUNK_SIZE = 2 ** 20


def _write_records_mcap(writer, conns, t, columns):
    """
    Write like :func:`_write_records` into rosbags' mcap writer, many records at once.

    The records, chunk boundaries, chunk indexes and statistics are those of
    ``Writer.write`` called message by message (a test compares the files byte for
    byte); the bytes of many records are built with numpy and appended in one go.
    """
    storage = writer.storage
    n, m = len(t), len(conns)
    t = np.asarray(t, dtype=np.uint64)
    if all(isinstance(c, np.ndarray) for c in columns):
        sizes = [c.shape[1] for c in columns]
        dtype = []
        for j, size in enumerate(sizes):
            dtype += [(f'h{j}', 'V31'), (f'd{j}', f'V{size}')]
        block = np.empty(n, np.dtype(dtype))
        head = np.zeros(n, _MCAP_HEAD)
        head['lt'] = t
        head['pt'] = t
        head['op'] = 5
        for j, (conn, column) in enumerate(zip(conns, columns)):
            head['len'] = 22 + sizes[j]
            head['cid'] = conn.id
            block[f'h{j}'] = head.view('V31')
            block[f'd{j}'] = np.ascontiguousarray(column).view(f'V{sizes[j]}').ravel()
        blob = block.tobytes()
        rec = np.tile(np.array([31 + s for s in sizes], np.int64), n)
    else:
        columns = [_split(c) for c in columns]
        parts, rec = [], []
        for k in range(n):
            tk = int(t[k])
            for conn, column in zip(conns, columns):
                data = column[k]
                parts.append(_MCAP_MESSAGE.pack(5, 22 + len(data), conn.id, 0, tk, tk))
                parts.append(data)
                rec.append(31 + len(data))
        blob = b''.join(parts)
        rec = np.array(rec, np.int64)
    cids = np.tile(np.array([c.id for c in conns]), n)
    times = np.repeat(t.astype(np.int64), m)
    ends = np.cumsum(rec)
    starts = ends - rec
    done = 0          # records written
    while done < len(rec):
        base = storage.chunk.bio.tell() - int(starts[done])
        # the first record that ends past the limit closes the chunk
        past = int(np.searchsorted(ends + base, _MCAP_CHUNK_SIZE, side='right'))
        stop = min(max(past + 1, done + 1), len(rec))
        seg = slice(done, stop)
        chunk = storage.chunk
        lo, hi = int(times[seg].min()), int(times[seg].max())
        chunk.message_start_time = min(lo, chunk.message_start_time)
        chunk.message_end_time = max(hi, chunk.message_end_time)
        storage.message_start_time = min(lo, storage.message_start_time)
        storage.message_end_time = max(hi, storage.message_end_time)
        offsets = (starts[seg] + base).tolist()
        seg_t = times[seg].tolist()
        seg_c = cids[seg]
        # channels in the order of their first record in the chunk (the index's order)
        first = {}
        for conn in conns:
            sel = np.flatnonzero(seg_c == conn.id)
            if len(sel):
                first[int(sel[0])] = (conn.id, sel.tolist())
        for _, (cid, sel) in sorted(first.items()):
            chunk.msgs[cid].extend(zip([seg_t[i] for i in sel], [offsets[i] for i in sel]))
            storage.channel_stats[cid] += len(sel)
        chunk.bio.write(blob[int(starts[done]):int(ends[stop - 1])])
        if chunk.bio.tell() > _MCAP_CHUNK_SIZE:
            _mcap_close_chunk(storage)
        done = stop
    for conn in conns:
        writer.counts[conn.id] += n
    if n:
        writer.min_timestamp = min(int(times.min()), writer.min_timestamp)
        writer.max_timestamp = max(int(times.max()), writer.max_timestamp)


def _mcap_close_chunk(storage):
    """
    Close rosbags' pending mcap chunk, as its ``close_chunk`` does, with numpy.

    Writes the chunk record (0x06) and one message index record (0x07) per channel,
    keeps the chunk index entry for the summary, and starts a new chunk. The message
    indexes (16 bytes a message) are what takes rosbags' own version long.
    """
    chunk = storage.chunk
    data = chunk.bio.getvalue()
    packed = storage.compressor(data)
    name = storage.compression.encode()
    out = storage.bio
    body = struct.pack('<QQQII', chunk.message_start_time, chunk.message_end_time, len(data),
                       0, len(name)) + name + struct.pack('<Q', len(packed))
    chunk_start = out.tell()
    out.write(struct.pack('<BQ', 0x06, len(body) + len(packed)))
    out.write(body)
    out.write(packed)
    chunk_end = out.tell()
    offsets = []
    for cid, msgs in chunk.msgs.items():
        offsets.append(struct.pack('<HQ', cid, out.tell()))
        index = np.array(msgs, dtype='<u8').reshape(-1, 2).tobytes()
        out.write(struct.pack('<BQHI', 0x07, 6 + len(index), cid, len(index)))
        out.write(index)
    entry = BytesIO()
    entry.write(struct.pack('<QQQQI', chunk.message_start_time, chunk.message_end_time,
                            chunk_start, chunk_end - chunk_start, 10 * len(offsets)))
    entry.write(b''.join(offsets))
    entry.write(struct.pack('<QI', out.tell() - chunk_end, len(name)) + name)
    entry.write(struct.pack('<QQ', len(packed), len(data)))
    storage.chunks.append(entry)
    storage.chunk = type(chunk)(2 ** 63 - 1, 0, BytesIO(), defaultdict(list))


_MCAP_HEAD = np.dtype([('op', 'u1'), ('len', '<u8'), ('cid', '<u2'), ('seq', '<u4'),
                       ('lt', '<u8'), ('pt', '<u8')])


def _write_records_sqlite3(writer, conns, t, columns):
    """Write like :func:`_write_records` into rosbags' sqlite3 writer, in one statement."""
    m = len(conns)
    data = [None] * (m * len(t))
    for j, column in enumerate(columns):
        data[j::m] = _split(column)
    times = np.repeat(np.asarray(t, np.int64), m).tolist()
    rows = zip([conn.id for conn in conns] * len(t), times, data)
    writer.storage.cursor.executemany(
        'INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)', rows)
    for conn in conns:
        writer.counts[conn.id] += len(t)
    if len(t):
        writer.min_timestamp = min(min(t), writer.min_timestamp)
        writer.max_timestamp = max(max(t), writer.max_timestamp)


def _recordswriter(writer):
    """
    Return the batched record writer for a rosbags ``Writer``, or the message-by-message one.

    The batched ones append to rosbags' storage objects directly (the per-message
    ``Writer.write`` costs ~10 us): used only for uncompressed bags whose storage has
    exactly the attributes they update.
    """
    from rosbags.rosbag2.enums import CompressionMode
    storage = getattr(writer, 'storage', None)
    plain = getattr(writer, 'compression_mode', None) == CompressionMode.NONE
    common = all(hasattr(writer, a) for a in ('counts', 'min_timestamp', 'max_timestamp'))
    if plain and common and type(storage).__name__ == 'McapWriter' and all(
            hasattr(storage, a) for a in ('bio', 'chunk', 'chunks', 'channel_stats',
                                          'compression', 'compressor', 'message_start_time',
                                          'message_end_time')) and all(
            hasattr(storage.chunk, a) for a in ('bio', 'msgs', 'message_start_time',
                                                'message_end_time')):
        return _write_records_mcap
    if plain and common and type(storage).__name__ == 'Sqlite3Writer' and hasattr(
            getattr(storage, 'cursor', None), 'executemany'):
        # a larger page cache for the inserts (the index on timestamp); the file is the
        # same
        storage.cursor.execute('PRAGMA cache_size=-65536')
        return _write_records_sqlite3
    return _write_records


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

    def __init__(self, path, storage, topics, batched=True):
        self._writer, self._conns = _open_writer(path, storage, topics)
        self._write = _recordswriter(self._writer) if batched else _write_records

    def write(self, t, columns):
        """Write one batch (see :func:`_write_records`); return the number of messages."""
        self._write(self._writer, self._conns, t, columns)
        return len(t) * len(columns)

    def close(self):
        """Finish the bag (writes metadata.yaml)."""
        if self._write is _write_records_mcap and self._writer.storage.chunk.bio.tell():
            _mcap_close_chunk(self._writer.storage)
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
