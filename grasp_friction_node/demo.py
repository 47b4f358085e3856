"""
The one-command demo: a generated grasp recording played live into the running node.

:func:`run_demo` (``grasp-friction demo``, or ``scripts/demo.sh`` on a fresh
machine):

1. generates the lift/shake/tilt scenario (:mod:`grasp_friction_node.scenario`)
   and writes it as an mcap bag, ``input_bag``;
2. starts the node as a separate process (the installed ``grasp_friction_node``
   executable) with the installed ``config/params.yaml``;
3. plays the bag into it over rclpy at its recorded rate (:class:`Player`; there
   is no ``ros2 bag play`` without a ROS install) while recording every output
   topic with raw (serialised) subscriptions (:class:`Recorder`), written to
   ``output_bag`` with the rosbags Writer;
4. stops the node, prints a summary (from the node's own ``/diagnostics``
   counters, and the recorded outputs checked against the offline replay of the
   same input), and writes ``plot.png`` and ``table.csv``.

The outputs go to ``./demo_output/`` by default; a previous demo's outputs there
are replaced, any other existing directory is refused. rclpy and rosbags are
imported inside the functions, so the package root never needs them.
"""

import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

#: File marking a directory as a demo's output (so a rerun may replace it).
MARKER = '.grasp_friction_demo'
#: The node's output topics (root namespace) and their types.
OUTPUT_TOPICS = {
    '/normal_forces': 'std_msgs/msg/Float64MultiArray',
    '/friction_wrench/finger_1': 'geometry_msgs/msg/WrenchStamped',
    '/friction_wrench/finger_2': 'geometry_msgs/msg/WrenchStamped',
    '/friction_wrench/finger_3': 'geometry_msgs/msg/WrenchStamped',
    '/markers': 'visualization_msgs/msg/MarkerArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
NODE_NAME = 'grasp_friction_node'
#: Outcome counters of the node's diagnostics shown when not zero.
UNANSWERED = ('waiting', 'stale', 'frame_mismatch', 'singular', 'infeasible', 'error')


class DemoError(Exception):
    """The demo cannot run or failed; the message says why and what to do."""


def message_class(msgtype):
    """Return the rclpy class of ``'pkg/msg/Name'`` (imports the ROS package)."""
    import importlib
    pkg, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def installed_params_file():
    """Return the node's parameters file: the installed one, else the source tree's."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(NODE_NAME)) / 'config' / 'params.yaml')
    except Exception:  # not on AMENT_PREFIX_PATH: look where pip puts data_files
        pass
    candidates.append(Path(sys.prefix) / 'share' / NODE_NAME / 'config' / 'params.yaml')
    candidates.append(Path(__file__).resolve().parents[1] / 'config' / 'params.yaml')
    for path in candidates:
        if path.is_file():
            return path
    raise DemoError("cannot find the node's config/params.yaml (is the package installed? "
                    'run scripts/setup_venv.sh)')


def node_command():
    """Return the command starting the node: the installed executable if there is one."""
    here = Path(sys.executable).parent / NODE_NAME
    if here.exists():
        return [str(here)]
    found = shutil.which(NODE_NAME)
    if found:
        return [found]
    return [sys.executable, '-m', 'grasp_friction_node.node']


class Recorder:
    """Raw subscriptions to the node's outputs; keeps ``(topic, receive ns, bytes)``."""

    def __init__(self, node, topics=OUTPUT_TOPICS, depth=1000):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.messages = []
        self.subscriptions = []
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self._clock = node.get_clock()
        for topic, msgtype in topics.items():
            self.subscriptions.append(node.create_subscription(
                message_class(msgtype), topic, self._callback(topic), qos, raw=True))

    def _callback(self, topic):
        def record(raw):
            self.messages.append((topic, time.time_ns(), bytes(raw)))
        return record

    def count(self, topic):
        """Return how many messages were recorded on ``topic``."""
        return sum(1 for t, _, _ in self.messages if t == topic)

    def write(self, path, topics=OUTPUT_TOPICS):
        """Write the recording as an mcap bag at ``path`` (must not exist)."""
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import get_typestore, Stores
        ts = get_typestore(Stores.ROS2_JAZZY)
        with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            conns = {t: writer.add_connection(t, msgtype, typestore=ts)
                     for t, msgtype in topics.items()}
            for topic, t_ns, raw in sorted(self.messages, key=lambda m: m[1]):
                writer.write(conns[topic], t_ns, raw)


class Player:
    """Publish a bag's messages at their recorded rate (serialised bytes, as recorded)."""

    def __init__(self, node, bag):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosbags.rosbag2 import Reader
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        with Reader(bag) as reader:
            self.publishers = {c.topic: node.create_publisher(message_class(c.msgtype),
                                                              c.topic, qos)
                               for c in reader.connections}
            self.messages = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
        self.published = dict.fromkeys(self.publishers, 0)

    def play(self, executor, rate=1.0):
        """Publish every message at its time; spin ``executor`` in between."""
        if not self.messages:
            return
        t_bag0 = self.messages[0][1]
        t0 = time.perf_counter()
        for topic, t_ns, raw in self.messages:
            due = t0 + (t_ns - t_bag0) * 1e-9 / rate
            while True:
                wait = due - time.perf_counter()
                if wait <= 0:
                    break
                executor.spin_once(timeout_sec=min(wait, 0.005))
            self.publishers[topic].publish(raw)
            self.published[topic] += 1


def _spin_until(executor, cond, timeout, check=None):
    end = time.monotonic() + timeout
    while not cond():
        if check is not None:
            check()
        if time.monotonic() > end:
            return False
        executor.spin_once(timeout_sec=0.02)
    return True


def _last_diagnostics(raw_messages, hardware_id='/' + NODE_NAME):
    """Return ``{key: value}`` of the node's last ``/diagnostics`` status."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    for topic, _, raw in reversed(raw_messages):
        if topic != '/diagnostics':
            continue
        msg = deserialize_message(raw, DiagnosticArray)
        for status in msg.status:
            if status.hardware_id == hardware_id:
                return {kv.key: kv.value for kv in status.values}
    return {}


def _prepare_output(out):
    """Return ``(out, previous)``: refuse a non-demo directory, find the one to replace."""
    out = Path(out)
    if out.exists() or out.is_symlink():
        if not out.is_dir() or not ((out / MARKER).exists() or not any(out.iterdir())):
            raise DemoError(f'{out} exists and is not a previous demo output; remove it or '
                            'choose another -o DIR')
        return out, out
    if not out.parent.is_dir():
        raise DemoError(f'directory {out.parent} does not exist')
    return out, None


def run_demo(output='demo_output', *, duration=8.0, rate=100.0, contacts_rate=25.0,
             params_file=None, timeout=30.0, stream=None):
    """
    Run the demo; return 0 on success.

    Parameters
    ----------
    output : str or pathlib.Path
        Output directory (replaced if it holds a previous demo's outputs).
    duration : float
        Length of the generated recording [s]; the demo takes about that plus
        ten seconds.
    rate, contacts_rate : float
        Rates of the recording's external wrench and contacts [Hz].
    params_file : str or pathlib.Path, optional
        Node parameters; default the installed ``config/params.yaml``.
    timeout : float
        Longest wait for the node to come up [s].
    stream : file, optional
        Where the summary is printed (default stdout).

    Raises
    ------
    DemoError
        The output directory is refused or the node does not start (nothing
        is left at ``output`` then), or the node answered nothing (the
        outputs are kept for a look at ``node.log``).

    """
    from . import scenario
    from .replay import make_settings, read_outputs, replay, ReplayError

    stream = sys.stdout if stream is None else stream
    t_start = time.perf_counter()
    out, previous = _prepare_output(output)
    params = Path(params_file) if params_file is not None else installed_params_file()
    try:
        settings = make_settings(params)
    except ReplayError as exc:
        raise DemoError(str(exc)) from None
    if settings.contacts_type != 'pose_array':
        raise DemoError('the demo plays PoseArray contacts; use a params file with '
                        'contacts_type: pose_array')

    def say(text):
        print(text, file=stream, flush=True)

    work = Path(tempfile.mkdtemp(prefix=f'.{out.name}.', suffix='.partial', dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(work, 0o777 & ~umask)   # mkdtemp makes it private; the result should not be
    try:
        input_bag = work / 'input_bag'
        sc = scenario.generate(duration=duration, rate=rate, contacts_rate=contacts_rate)
        scenario.write_bag(sc, input_bag, storage='mcap')
        say(f'demo: generated {len(sc.stamps_ns)} wrench samples and '
            f'{len(sc.contacts_stamps_ns)} contacts over {duration:g} s '
            '(lift, shake, tilt)')
        live = _play_live(input_bag, work, params, timeout, say)

        # The same input through the offline replay (batched), for the plot, the table
        # and as a check of the live outputs.
        rep = replay(input_bag, work / 'replay_bag', settings=settings, csv=work / 'table.csv',
                     plot=work / 'plot.png')
        recorded = read_outputs(work / 'output_bag')
        offline = read_outputs(work / 'replay_bag')
        (work / MARKER).write_text('written by grasp-friction demo; a rerun replaces this '
                                   'directory\n')
        shutil.rmtree(work / 'replay_bag')
        _commit(work, out, previous)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise

    diag = live['diagnostics']
    n_live = len(recorded['normal_forces'])
    lines = [
        '',
        'demo summary',
        f"  played      {live['published']['/contacts']} contacts + "
        f"{live['published']['/external_wrench']} external_wrench messages into the node "
        f"(pid {live['pid']}) in {live['play_seconds']:.1f} s",
        f'  node        received {diag.get("received_contacts", "?")} contacts + '
        f'{diag.get("received_wrench", "?")} wrench; answered {diag.get("answered", "?")} '
        f'pairs, {diag.get("infeasible_solves", "?")} infeasible, '
        f'{diag.get("invalid", "?")} invalid'
        + ''.join(f', {k} {diag[k]}' for k in UNANSWERED if diag.get(k, '0') != '0'),
    ]
    try:
        received = int(diag['received_contacts']) + int(diag['received_wrench'])
    except (KeyError, ValueError):
        received = None
    played = sum(live['published'].values())
    if received is not None and received < played:
        lines.append(f'  note        the node received {received} of {played} messages: it fell '
                     'behind the recording and its input queue (qos_depth) dropped the oldest; '
                     "its solves take longer than the recording's period (try --rate)")
    lines += [
        f'  recorded    {n_live} normal_forces, '
        f"{len(recorded['friction_wrenches'])} x 3 friction wrenches, "
        f"{live['counts']['/markers']} marker arrays, "
        f"{live['counts']['/diagnostics']} diagnostics",
    ]
    lines.append('  check       ' + compare_line(recorded, offline))
    peak = float(np.max(offline['normal_forces'])) if len(offline['normal_forces']) else 0.0
    lines += [
        f'  offline     {rep.pairs} pairs, {rep.infeasible} infeasible (shaded in the plot), '
        f'peak normal force {peak:.2f} N',
        '',
        f'outputs in {out.resolve()}/',
        '  input_bag/    the generated recording (mcap): contacts, external_wrench',
        "  output_bag/   the node's outputs recorded live (mcap): normal_forces, "
        'friction_wrench/finger_1..3, markers, /diagnostics',
        '  plot.png      normal forces, friction use |F_i|/(mu N_i), required mu over time',
        '  table.csv     one row per solve (offline replay of input_bag)',
        "  node.log      the node's console output",
        f'done in {time.perf_counter() - t_start:.1f} s',
    ]
    say('\n'.join(lines))
    if n_live == 0:
        raise DemoError(f'the node answered nothing; see {out / "node.log"}')
    return 0


def compare_line(live, offline, tol=1e-9):
    """
    Return one line comparing the live outputs with the offline replay of the same input.

    A live answer counts as equal if the replay has an answer with the same stamp whose
    normal forces and friction wrenches agree to ``tol``. They may not all: the node takes
    its two input topics in arrival order, and a backlogged executor may take a contacts
    message before a wrench published just before it (the replay follows the recorded
    order exactly), or its input queue may drop messages.
    """
    n, m = len(live['normal_forces']), len(offline['normal_forces'])
    if n == 0:
        return 'no live answers to compare'
    by_stamp = {}
    for k, stamp in enumerate(offline['friction_stamp_ns'].tolist()):
        by_stamp.setdefault(stamp, []).append(k)
    equal, worst, in_order = 0, 0.0, 0
    for k, stamp in enumerate(live['friction_stamp_ns'].tolist()):
        best = math.inf
        for j in by_stamp.get(stamp, ()):
            d = max(float(np.abs(live['normal_forces'][k] - offline['normal_forces'][j]).max()),
                    float(np.abs(live['friction_wrenches'][k]
                                 - offline['friction_wrenches'][j]).max()))
            best = min(best, d)
            in_order += int(j == k and d <= tol)
        if best <= tol:
            equal += 1
            worst = max(worst, best)
    if equal == n == m:
        return (f'all {n} live answers equal the offline replay of input_bag '
                f'(max difference {worst:.1e}; {in_order} in the same order)')
    return (f'{equal} of {n} live answers equal an answer of the offline replay of '
            f'input_bag ({m} answers; max difference {worst:.1e}); the others paired other '
            'messages, as the node took its two topics in another order than recorded or '
            'dropped some')


def _commit(work, out, previous):
    """Move the finished ``work`` directory to ``out``, replacing ``previous``."""
    trash = None
    if previous is not None:
        trash = Path(tempfile.mkdtemp(prefix=f'.{out.name}.', suffix='.old', dir=out.parent))
        os.rename(previous, trash / 'old')
    try:
        os.rename(work, out)
    except BaseException:
        if trash is not None:
            os.rename(trash / 'old', previous)
        raise
    if trash is not None:
        shutil.rmtree(trash, ignore_errors=True)


def _ros_environment():
    """Return the environment for the node and this process: localhost discovery by default."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _play_live(input_bag, work, params, timeout, say):
    """Start the node, play ``input_bag`` into it, record; return what happened."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    env = _ros_environment()
    domain = int(env.get('ROS_DOMAIN_ID') or 0)
    log_path = work / 'node.log'
    cmd = node_command() + ['--ros-args', '--params-file', str(params)]
    say(f'demo: starting the node: {" ".join(cmd)}  (ROS_DOMAIN_ID={domain}, '
        f'discovery {env["ROS_AUTOMATIC_DISCOVERY_RANGE"]})')
    with open(log_path, 'wb') as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                stdin=subprocess.DEVNULL)
    previous_range = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = env['ROS_AUTOMATIC_DISCOVERY_RANGE']
    context = rclpy.Context()
    try:
        rclpy.init(context=context, domain_id=domain)
        node = rclpy.create_node('grasp_friction_demo_player', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            recorder = Recorder(node)
            player = Player(node, input_bag)

            def alive():
                if proc.poll() is not None:
                    tail = log_path.read_text(errors='replace').strip().splitlines()[-5:]
                    raise DemoError(f'the node exited with code {proc.returncode} before the '
                                    'demo finished: ' + ' | '.join(tail))

            outputs = [s for s, t in zip(recorder.subscriptions, OUTPUT_TOPICS)
                       if t != '/diagnostics']
            up = _spin_until(executor, lambda: all(
                p.get_subscription_count() >= 1 for p in player.publishers.values())
                and all(s.get_publisher_count() >= 1 for s in outputs), timeout, alive)
            if not up:
                raise DemoError(f'the node did not come up within {timeout:g} s; see '
                                f'{log_path}')
            _spin_until(executor, lambda: False, 0.3, alive)  # let reliable matching settle
            say(f'demo: node up; playing {len(player.messages)} messages at the recorded rate')
            t0 = time.perf_counter()
            player.play(executor)
            play_seconds = time.perf_counter() - t0
            # Let the last answers arrive, then wait for a diagnostics report that counts
            # every message played.
            expected = sum(player.published.values())
            _settle(executor, recorder, alive)
            _spin_until(executor, lambda: _received(recorder) >= expected, 3.0, alive)
            diagnostics = _last_diagnostics(recorder.messages)
        finally:
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        if previous_range is None:
            os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = previous_range
        _stop(proc)
    recorder.write(work / 'output_bag')
    return {'published': player.published, 'play_seconds': play_seconds, 'pid': proc.pid,
            'diagnostics': diagnostics,
            'counts': {t: recorder.count(t) for t in OUTPUT_TOPICS}}


def _received(recorder):
    """Return the node's received message count from its latest diagnostics (0 if none)."""
    diag = _last_diagnostics(recorder.messages[-50:]) if recorder.messages else {}
    try:
        return int(diag.get('received_contacts', 0)) + int(diag.get('received_wrench', 0))
    except ValueError:
        return 0


def _settle(executor, recorder, alive, quiet=0.5, longest=5.0):
    """Spin until no output arrived for ``quiet`` seconds (at most ``longest``)."""
    end = time.monotonic() + longest
    count, since = len(recorder.messages), time.monotonic()
    while time.monotonic() < end:
        alive()
        executor.spin_once(timeout_sec=0.02)
        if len(recorder.messages) != count:
            count, since = len(recorder.messages), time.monotonic()
        elif time.monotonic() - since >= quiet:
            return


def _stop(proc, grace=5.0):
    """Stop the node process we started: SIGINT, then SIGTERM, then SIGKILL."""
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 2.0)):
        proc.send_signal(sig)
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue
    proc.kill()
    proc.wait()
