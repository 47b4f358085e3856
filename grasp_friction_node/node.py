"""
The ``grasp_friction_node`` ROS 2 node: contacts and external wrench in, grip out.

A thin rclpy shell around :class:`grasp_friction_node.pipeline.Pipeline`, which
holds every rule (pairing, stamp tolerance, frame check, basis reuse, warm
start, counters); this module only declares parameters, converts messages and
publishes. Topics (relative, so they remap; see ``docs/node.md``):

- in ``contacts``: ``geometry_msgs/PoseArray`` or ``sensor_msgs/PointCloud2``
  (parameter ``contacts_type``); in ``external_wrench``:
  ``geometry_msgs/WrenchStamped`` in the contacts' frame.
- out ``normal_forces`` (``std_msgs/Float64MultiArray``, remap onto a
  ros2_control ``forward_command_controller``'s ``~/commands``),
  ``friction_wrench/finger_1`` .. ``_3`` (``geometry_msgs/WrenchStamped``),
  ``markers`` (``visualization_msgs/MarkerArray``) and ``/diagnostics``.

No callback raises and nothing non-finite is published: bad input is logged
(throttled, one throttle per kind of problem), counted and reported on
``/diagnostics``.

The executable spins the node in rclpy's ``EventsExecutor`` by default
(``--executor single`` picks the ``SingleThreadedExecutor``), see
:func:`make_executor`.
"""

import argparse
import faulthandler
import gc
import inspect
from pathlib import Path
import signal
import sys
import threading
import time

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseArray, WrenchStamped
from grasp_friction_node.messages import build_header, float64_multi_array_cdr_prefix
from grasp_friction_node.messages import friction_cone_triangles, MessageError, MessageTypes
from grasp_friction_node.messages import normal_forces_layout, ns_to_sec_nanosec, slip_colour
from grasp_friction_node.messages import wrench_stamped_from_cdr
from grasp_friction_node.pipeline import CONTACTS, EXTERNAL_WRENCH, OK, PARAMETER_SPECS
from grasp_friction_node.pipeline import PARAMETERS, Pipeline, Settings, WAITING, WARN
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import ParameterType, SetParametersResult
import rclpy
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import install_signal_handlers, SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

RCLError = rclpy_implementation.RCLError
#: rcl's refusal of the command line, a params file it cannot parse among them.
RCLInvalidROSArgsError = rclpy_implementation.RCLInvalidROSArgsError

NODE_NAME = 'grasp_friction_node'
#: Seconds between two log lines about the same kind of problem.
LOG_THROTTLE = 2.0
#: Facets of a drawn friction cone.
CONE_FACETS = 8
#: Executors :func:`make_executor` builds; the first is the executable's default.
EXECUTORS = ('events', 'single')
#: Longest wait of one ``spin_once`` in :func:`spin` [s].
SPIN_TIMEOUT = 0.1

_ROS_TYPES = {
    'double': ParameterType.PARAMETER_DOUBLE,
    'double_array': ParameterType.PARAMETER_DOUBLE_ARRAY,
    'integer': ParameterType.PARAMETER_INTEGER,
    'bool': ParameterType.PARAMETER_BOOL,
    'string': ParameterType.PARAMETER_STRING,
    'string_array': ParameterType.PARAMETER_STRING_ARRAY,
}
_LEVELS = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)


def parameter_descriptor(spec):
    """
    Return the ``ParameterDescriptor`` of a :class:`~grasp_friction_node.pipeline.ParamSpec`.

    Numbers get a range (rclpy rejects out-of-range sets before the node's
    own check); ``friction_coefficient`` is dynamically typed so that both
    ``0.5`` and ``[0.5, 0.6, 0.5]`` are accepted.
    """
    unit = f' [{spec.unit}]' if spec.unit and spec.unit != '1' else ''
    choices = f" One of: {', '.join(spec.choices)}." if spec.choices else ''
    d = ParameterDescriptor(
        name=spec.name, description=spec.description + unit + choices,
        read_only=spec.read_only)
    if spec.kind == 'double_array':
        d.dynamic_typing = True
        d.additional_constraints = f'1 or 3 values in ({spec.low:g}, {spec.high:g}]'
    else:
        d.type = _ROS_TYPES[spec.kind]
    if spec.kind == 'double':
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
        if spec.low_open:
            d.additional_constraints = f'> {spec.low:g}'
    elif spec.kind == 'integer':
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                        step=1)]
    return d


def make_executor(kind='events', context=None):
    """
    Return an rclpy executor: ``'events'`` or ``'single'`` (see :data:`EXECUTORS`).

    ``events`` is ``rclpy.experimental.EventsExecutor``: it dispatches from
    the middleware's callbacks in C++ instead of rebuilding a wait set in
    Python for every message, which at 1 kHz is most of the CPU a message
    costs. Spin it with :func:`spin`, not its own ``spin()``. An rclpy
    without it (Jazzy before 7.1.4) gets the ``SingleThreadedExecutor``,
    with a warning.

    Raises
    ------
    ValueError
        For another ``kind``.

    """
    if kind not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}, got {kind!r}")
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            print(f'{NODE_NAME}: this rclpy has no EventsExecutor; using the '
                  'SingleThreadedExecutor', file=sys.stderr)
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin(executor, context=None):
    """
    Spin ``executor`` until ``context`` (default: rclpy's) shuts down.

    The ``EventsExecutor`` of rclpy 7.1.6 (the Jazzy wheels) never
    dispatches anything from its ``spin()`` and ignores SIGINT there, so it
    is spun with ``spin_once(timeout)``; the timeout only bounds how soon
    a shutdown is noticed.

    Raises
    ------
    KeyboardInterrupt, rclpy.executors.ExternalShutdownException
        As the executor's own ``spin()`` does, on SIGINT / SIGTERM. An
        ``RCLError`` raised because the context was shut down meanwhile is a
        return, not an error.

    """
    context = rclpy.get_default_context() if context is None else context
    try:
        if isinstance(executor, SingleThreadedExecutor):
            executor.spin()
            return
        while context.ok():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)
    except RCLError:
        # rclpy's signal handler shuts the context down from its own thread: between the
        # executor's ok() and its next wait set that is "the given context is not valid"
        if context.ok():
            raise


class _WithInfo:
    """
    Give a ``(msg, info)`` subscription callback to either executor.

    rclpy passes the message info when the callback's signature takes two
    arguments. The ``SingleThreadedExecutor`` then calls ``cb(msg, info)``,
    but the ``EventsExecutor`` (rclpy 7.1.6) calls ``cb((msg, info))``;
    this accepts both.
    """

    __signature__ = inspect.Signature([
        inspect.Parameter('msg', inspect.Parameter.POSITIONAL_ONLY),
        inspect.Parameter('info', inspect.Parameter.POSITIONAL_ONLY)])

    def __init__(self, callback):
        self._callback = callback

    def __call__(self, msg, info=None):
        if info is None:
            msg, info = msg
        self._callback(msg, info)


def _ros_value(spec, value):
    """Return a default in the type rclpy expects for ``spec.kind``."""
    if spec.kind in ('double_array', 'string_array'):
        return list(value)
    return value


class GraspFrictionNode(Node):
    """
    Solve the grip of a three-finger grasp for every contacts/wrench pair.

    Parameters are those of :data:`grasp_friction_node.pipeline.PARAMETERS`;
    keyword arguments go to :class:`rclpy.node.Node` (``context``,
    ``parameter_overrides``, ``namespace``, ...).

    Raises
    ------
    ValueError
        At start-up, if the parameter set is not acceptable (the message is
        the reason). Later changes are rejected instead, with the reason.

    """

    def __init__(self, node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self._lock = threading.Lock()
        values = {}
        for spec in PARAMETERS:
            param = self.declare_parameter(spec.name, _ros_value(spec, spec.default),
                                           parameter_descriptor(spec))
            values[spec.name] = param.value
        settings = Settings().with_changes(values)
        reason = settings.validate()
        if reason:
            raise ValueError(f'bad parameters: {reason}')
        self._pipeline = Pipeline(settings)
        self._types = MessageTypes.from_rclpy()
        self._loggers = {}
        self._log_next = {}
        self.node_errors = 0
        self._last_markers = -float('inf')
        self._markers_msg = None
        self._set_forces_layout(settings.joint_names)

        if settings.qos == 'sensor_data':
            qos_in = qos_profile_sensor_data
        else:
            qos_in = QoSProfile(depth=settings.qos_depth, history=HistoryPolicy.KEEP_LAST,
                                reliability=ReliabilityPolicy.RELIABLE)
        qos_out = QoSProfile(depth=settings.qos_depth, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE)
        # No QoS event handlers on the outputs: each one is two more entities in every
        # wait of the executor (measurable at 1 kHz), and a RELIABLE + VOLATILE
        # publisher is compatible with every subscriber but a TRANSIENT_LOCAL one.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._pub_forces = self.create_publisher(Float64MultiArray, 'normal_forces', qos_out,
                                                 event_callbacks=quiet)
        self._pub_friction = [
            self.create_publisher(WrenchStamped, f'friction_wrench/finger_{i + 1}', qos_out,
                                  event_callbacks=quiet)
            for i in range(3)]
        self._friction_msgs = [WrenchStamped() for _ in range(3)]
        self._pub_markers = self.create_publisher(MarkerArray, 'markers', qos_out,
                                                  event_callbacks=quiet)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10,
                                               event_callbacks=quiet)
        contacts_type = PointCloud2 if settings.contacts_type == 'point_cloud2' else PoseArray
        self._subs = {
            CONTACTS: self.create_subscription(contacts_type, 'contacts',
                                               _WithInfo(self._on_contacts), qos_in),
            # raw: the wrench's CDR is read directly, at a tenth of rclpy's cost
            EXTERNAL_WRENCH: self.create_subscription(WrenchStamped, 'external_wrench',
                                                      _WithInfo(self._on_wrench), qos_in,
                                                      raw=True)}
        self._last_seq = {CONTACTS: None, EXTERNAL_WRENCH: None}
        #: Messages lost before the node read them (queue overflow), per input.
        self.dropped = {CONTACTS: 0, EXTERNAL_WRENCH: 0}
        self._dropped_reported = 0
        self._diag_timer = self.create_timer(1.0 / settings.diagnostics_rate, self._on_diag)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().debug(f'grasp_friction_node package at {Path(__file__).parent}')
        self.get_logger().info(
            f"listening on '{self.resolve_topic_name('contacts')}' ({contacts_type.__name__}) "
            f"and '{self.resolve_topic_name('external_wrench')}', QoS {settings.qos}")

    @property
    def pipeline(self):
        """Return the :class:`~grasp_friction_node.pipeline.Pipeline` (counters, last result)."""
        return self._pipeline

    # Parameters -------------------------------------------------------------

    def _on_set_parameters(self, params):
        """Accept a parameter set only if the whole new set of settings is valid."""
        try:
            changes = {p.name: p.value for p in params if p.name in PARAMETER_SPECS}
            if not changes:
                return SetParametersResult(successful=True)
            with self._lock:
                settings = self._pipeline.settings.with_changes(changes)
                reason = self._pipeline.update_settings(settings)
            if reason:
                self._log('parameters', f'rejected parameter change: {reason}')
                return SetParametersResult(successful=False, reason=reason)
            if 'joint_names' in changes:
                self._set_forces_layout(settings.joint_names)
            if 'diagnostics_rate' in changes:
                self._diag_timer.timer_period_ns = round(1e9 / settings.diagnostics_rate)
            return SetParametersResult(successful=True)
        except Exception as exc:  # a malformed value must not escape into rclpy
            return SetParametersResult(successful=False, reason=f'rejected: {exc!r}')

    def _set_forces_layout(self, joint_names):
        """
        Prepare ``normal_forces``: the message, and its serialized form up to the data.

        Publishing the serialized bytes skips rclpy's conversion of the
        message, half the cost of the publish. The bytes are checked against
        rclpy's deserialiser once; if they do not match, the message is used.
        """
        layout = normal_forces_layout(self._types, joint_names)
        self._forces_msg = Float64MultiArray(layout=layout)
        prefix = float64_multi_array_cdr_prefix(layout, 3)
        probe = np.array([1.5, -2.25, 1e300])
        try:
            check = deserialize_message(prefix + probe.tobytes(), Float64MultiArray)
            ok = (sys.byteorder == 'little' and check.layout == layout
                  and list(check.data) == probe.tolist())
        except Exception:
            ok = False
        self._forces_prefix = prefix if ok else None

    # Inputs -----------------------------------------------------------------

    def _on_contacts(self, msg, info):
        try:
            self._count_lost(CONTACTS, info)
            with self._lock:
                outcome = self._pipeline.on_contacts(msg)
            self._handle(outcome)
        except Exception as exc:  # never raise out of a callback
            self._node_error(exc)

    def _on_wrench(self, data, info):
        try:
            self._count_lost(EXTERNAL_WRENCH, info)
            msg = _wrench_from_raw(data)
            with self._lock:
                outcome = self._pipeline.on_wrench(msg)
            self._handle(outcome)
        except Exception as exc:  # never raise out of a callback
            self._node_error(exc)

    def _count_lost(self, kind, info):
        """
        Count messages the middleware dropped before this node read them.

        A gap in the publisher's sequence numbers means the input queue
        overflowed (the node was slower than the sender). Counted only while
        one publisher is matched: several publishers number independently.
        """
        seq = info.get('publication_sequence_number') if isinstance(info, dict) else None
        last = self._last_seq[kind]
        self._last_seq[kind] = seq
        if seq is None or last is None or seq <= last + 1:
            return
        if self._subs[kind].get_publisher_count() == 1:
            self.dropped[kind] += seq - last - 1
            self._log('dropped', f'{kind}: {seq - last - 1} messages dropped before the node '
                      'read them (input queue full: the node is slower than the sender)')

    def _node_error(self, exc):
        self.node_errors += 1
        self._log('node_error', f'callback failed: {exc!r}', error=True)

    def _log(self, kind, text, error=False):
        """
        Log ``text`` at most once per LOG_THROTTLE seconds for each ``kind``.

        Waiting for the first message of a kind is normal and logged as INFO,
        callback failures as ERROR, everything else as WARN.
        """
        # Checked here first: rclpy's throttle inspects the caller's frame and file
        # before it decides, which costs more than a solve on every suppressed call.
        now = time.monotonic()
        if now < self._log_next.get(kind, 0.0):
            return
        self._log_next[kind] = now + LOG_THROTTLE
        logger = self._loggers.get(kind)
        if logger is None:
            logger = self._loggers[kind] = self.get_logger().get_child(kind)
        log = logger.error if error else logger.info if kind == WAITING else logger.warning
        log(text, throttle_duration_sec=LOG_THROTTLE)

    def _handle(self, outcome):
        if outcome.reason:
            self._log(outcome.kind, outcome.reason)
        if outcome.publish:
            self._publish(outcome.result)

    # Outputs ----------------------------------------------------------------

    def _publish(self, result):
        """
        Publish one answer: normal forces first (latency), then the rest.

        ``normal_forces`` goes out as serialized bytes (a fixed prefix and the
        three doubles); the other messages are allocated once and refilled:
        constructing rclpy messages costs more than the solve. Friction
        wrenches and markers are only built and sent while someone
        subscribes to them.
        """
        forces = result.normal_forces
        if self._forces_prefix is not None and forces.shape == (3,) \
                and forces.dtype == np.float64:
            self._pub_forces.publish(self._forces_prefix + forces.tobytes())
        else:
            msg = self._forces_msg
            msg.data = forces.tolist()
            self._pub_forces.publish(msg)
        stamp = None
        for pub, msg, i in zip(self._pub_friction, self._friction_msgs, range(3)):
            if not pub.get_subscription_count():
                continue
            if stamp is None:
                stamp = ns_to_sec_nanosec(result.stamp_ns)
                wrenches = result.friction_wrenches.tolist()
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
            msg.header.frame_id = result.frame_id
            f, m = msg.wrench.force, msg.wrench.torque
            f.x, f.y, f.z, m.x, m.y, m.z = wrenches[i]
            pub.publish(msg)
        settings = self._pipeline.settings
        if settings.publish_markers:
            # the clock before the subscriber count: it is the cheaper check
            now = time.monotonic()
            if (now - self._last_markers >= 1.0 / settings.markers_rate
                    and self._pub_markers.get_subscription_count()):
                self._last_markers = now
                header = build_header(self._types, result.stamp_ns, result.frame_id)
                self._pub_markers.publish(self.markers(result, header))

    def markers(self, result, header):
        """
        Return the ``MarkerArray`` drawing one answer.

        ``DELETEALL`` first, then per finger ``i`` (marker id ``i``): namespace
        ``cone`` a friction cone (``TRIANGLE_LIST``, :data:`CONE_FACETS`
        facets) of half-angle ``atan(mu_i)`` and height
        ``marker_force_scale * N_i``; ``normal`` an arrow of the normal force,
        ending at the contact; ``friction`` an arrow of the friction force,
        from the contact. All three are coloured by the slip margin
        (:func:`~grasp_friction_node.messages.slip_colour`).

        The array is built once and refilled in place on every call (building
        rclpy messages is what costs time here), so a caller keeping it must
        copy it before the next call.
        """
        if self._markers_msg is None:
            self._markers_msg = _empty_markers()
        markers = self._markers_msg.markers
        scale = self._pipeline.settings.marker_force_scale
        points = result.points
        shaft = 0.03 * float(max(1e-3, abs(points - points.mean(axis=0)).max()))
        for m in markers:
            m.header = header
        for i in range(3):
            cone, normal, friction = markers[1 + 3 * i:4 + 3 * i]
            p, n = points[i], result.normals[i]
            t1, t2 = result.tangent_frames[i]
            force = float(result.normal_forces[i])
            r, g, b, a = slip_colour(float(result.slip_margin[i]))
            tri = friction_cone_triangles(p, n, t1, t2, float(result.mu[i]), scale * force,
                                          CONE_FACETS)
            _fill(cone.points, tri.tolist())
            _fill(normal.points, [(p - scale * force * n).tolist(), p.tolist()])
            _fill(friction.points,
                  [p.tolist(), (p + scale * result.friction_wrenches[i, :3]).tolist()])
            for m, alpha in ((cone, 0.4), (normal, a), (friction, a)):
                m.color.r, m.color.g, m.color.b, m.color.a = r, g, b, alpha
            for m in (normal, friction):
                m.scale.x, m.scale.y, m.scale.z = shaft, 2.0 * shaft, 3.0 * shaft
        return self._markers_msg

    def _on_diag(self):
        try:
            with self._lock:
                report = self._pipeline.diagnostics()
                settings = self._pipeline.settings
            level, message = report.level, report.message
            dropped = sum(self.dropped.values())
            if dropped > self._dropped_reported and level == OK:
                level = WARN
                message = (f'{dropped - self._dropped_reported} input messages dropped before '
                           'the node read them; ' + message)
            self._dropped_reported = dropped
            values = [KeyValue(key=k, value=v) for k, v in report.values]
            values += [KeyValue(key='dropped_contacts', value=str(self.dropped[CONTACTS])),
                       KeyValue(key='dropped_wrench', value=str(self.dropped[EXTERNAL_WRENCH])),
                       KeyValue(key='node_errors', value=str(self.node_errors)),
                       KeyValue(key='contacts_type', value=settings.contacts_type),
                       KeyValue(key='qos', value=settings.qos)]
            status = DiagnosticStatus(
                level=_LEVELS[level], name=f'{self.get_name()}: grasp friction',
                message=message, hardware_id=self.get_fully_qualified_name(),
                values=values)
            array = DiagnosticArray(status=[status])
            array.header.stamp = self.get_clock().now().to_msg()
            self._pub_diag.publish(array)
        except Exception as exc:  # never raise out of a callback
            self._node_error(exc)


def _wrench_from_raw(data):
    """
    Return the serialized ``WrenchStamped`` ``data`` as a message the pipeline reads.

    Classic CDR is read directly; anything else goes through rclpy's
    deserialiser. Bytes that neither can read are returned as they are, and
    the pipeline counts them ``invalid`` (unreadable message).
    """
    try:
        return wrench_stamped_from_cdr(data)
    except MessageError:
        try:
            return deserialize_message(bytes(data), WrenchStamped)
        except Exception:
            return data


def _empty_markers():
    """Return the marker array :meth:`GraspFrictionNode.markers` fills in."""
    lifetime = Duration(sec=1, nanosec=0)
    out = [Marker(action=Marker.DELETEALL)]
    for i in range(3):
        for ns, kind, n in (('cone', Marker.TRIANGLE_LIST, 3 * CONE_FACETS),
                            ('normal', Marker.ARROW, 2), ('friction', Marker.ARROW, 2)):
            m = Marker(ns=ns, id=i, type=kind, action=Marker.ADD, lifetime=lifetime,
                       points=[Point() for _ in range(n)])
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = 1.0
            out.append(m)
    return MarkerArray(markers=out)


def _fill(points, values):
    """Set ``geometry_msgs/Point`` objects in place from ``[[x, y, z], ...]``."""
    for pt, (x, y, z) in zip(points, values):
        pt.x, pt.y, pt.z = x, y, z


def parse_options(args=None):
    """
    Return the executable's own options from ``args`` (default ``sys.argv``).

    ROS arguments (``--ros-args ...``) are left to rclpy; the rest is
    ``[--executor {events,single}]``. A bad option exits with code 2 and
    the usage.
    """
    argv = remove_ros_args(sys.argv if args is None else list(args))
    parser = argparse.ArgumentParser(
        prog=NODE_NAME, description='Minimum normal forces of a three-finger grasp '
        '(parameters and topics: docs/node.md).')
    parser.add_argument('--executor', choices=EXECUTORS, default=EXECUTORS[0],
                        help='rclpy executor to spin in (default: %(default)s)')
    return parser.parse_args(argv[1:])


#: Stop signals. During start-up they are only noted (rclpy's handler would shut the
#: context down under the node's constructors: an RCLError); rclpy's are installed to spin.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def main(args=None):
    """
    Run the node until shutdown (Ctrl-C / SIGTERM); return the exit code.

    A SIGINT / SIGTERM during start-up is noted, and the node stops cleanly (exit
    code 0) once it is made, without spinning.
    """
    stops = []
    for signum in STOP_SIGNALS:
        signal.signal(signum, lambda signum, frame: stops.append(signum))
    try:
        # (rcl parses the ROS arguments here first, the params files among them: what it
        # refuses, rclpy.init below would refuse alike)
        options = parse_options(args)
    except RCLInvalidROSArgsError as exc:   # e.g. a params file rcl cannot parse
        print(f'{NODE_NAME}: {" ".join(str(exc).split())}', file=sys.stderr)
        return 1
    # a crash in the middleware (C++) prints the Python stack it happened under
    faulthandler.enable()
    node = executor = None
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = GraspFrictionNode()
        executor = make_executor(options.executor)
        executor.add_node(node)
        node.get_logger().info(f'spinning in the {type(executor).__name__}')
        # the start-up objects (modules, messages, the solver's tables) are permanent:
        # keep the collector from rescanning them, a pause of ~1 ms at 1 kHz
        gc.freeze()
        # rclpy's handlers shut the context down (a stop in spin); they chain to the above
        install_signal_handlers(SignalHandlerOptions.ALL)
        if stops:
            return 0
        spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as exc:  # bad start-up parameters: say why, stop
        print(f'{NODE_NAME}: {exc}', file=sys.stderr)
        return 1
    finally:
        # the executor first: the EventsExecutor holds callbacks into the node's handles
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
