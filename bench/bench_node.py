"""
Latency of grasp_friction_node at 1 kHz, against a bare echo node in the same run.

Three processes per measurement, on a ROS domain of their own with
localhost discovery:

- the system under test: either a bare *echo* node (subscribes
  ``external_wrench``, publishes ``normal_forces = [f_x, f_y, f_z]``, the same
  executor and QoS as the real node) or the installed ``grasp_friction_node``
  executable started with ``--executor KIND --params-file config/params.yaml``;
- a *publisher* process: fixed contacts (the paper's Example 2, stamped 0:
  static), then the wrench at 1 kHz for ``--seconds`` (after one second of
  warm-up that is not counted), each stamped with its publication time;
- this process, the *receiver*, subscribed to ``normal_forces``.

Latency is the receipt time of ``normal_forces`` minus the publication time
of the wrench it answers (both ``time.time_ns()`` on this machine). The
answers are matched to wrenches by value: message ``k`` carries the weight
``5 + 0.0004 k`` N, and the answer's forces identify it (for the node, by
nearest neighbour among the library's answers to every ``k``).

Every process spins the same kind of executor (``--executor``: ``events``,
``single`` or ``both``, the default, which measures each kind in turn, round
by round), built by the node's own ``make_executor``.

Run: ``.venv/bin/python bench/bench_node.py [--seconds 10] [--rounds 1]
[--executor both] [--objective max]`` (``--objective`` overrides the params file's with
``-p objective:=...``).
"""

import argparse
import json
import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / 'config' / 'params.yaml'
P2 = np.array([[1.0, 0.0, 0.0], [-0.5, 0.8660254037844386, 0.0],
               [-0.5, -0.8660254037844386, 0.0]])
N2 = -P2
RATE = 1000.0
WARMUP = 1.0
BASE, STEP = 5.0, 0.0004
#: The node's objective, if not the params file's (``--objective``).
OBJECTIVE = None
#: The node's own diagnostics counters printed after each run.
COUNTERS = ('received_wrench', 'answered', 'dropped_wrench', 'stale', 'invalid', 'error')
#: The issue's targets: answered [%], median and p99 latency [ms], median above echo [ms].
TARGETS = {'answered_pct': 99.9, 'median_ms': 1.0, 'p99_ms': 3.0, 'above_echo_ms': 0.3}


def load(k):
    """Return the external wrench of message ``k``: a weight of ``5 + 0.0004 k`` N along -z."""
    return np.array([0.0, 0.0, -(BASE + STEP * k), 0.0, 0.0, 0.0])


def _contacts_msg():
    from geometry_msgs.msg import Pose, PoseArray
    from grasp_friction_node.scenario import quaternion_from_z_axis
    msg = PoseArray()
    msg.header.frame_id = 'object'  # stamp 0: static contacts
    for p, n in zip(P2, N2):
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = map(float, p)
        q = np.asarray(quaternion_from_z_axis(n), float).ravel()
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = \
            map(float, q)
        msg.poses.append(pose)
    return msg


def run_publisher(seconds, out, contacts):
    """Publish the contacts, then wrenches at 1 kHz; write ``[[k, t_pub_ns], ...]`` to ``out``."""
    import rclpy
    from geometry_msgs.msg import PoseArray, WrenchStamped
    from rclpy.qos import QoSProfile
    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    qos = QoSProfile(depth=10)
    pub_w = node.create_publisher(WrenchStamped, 'external_wrench', qos)
    pub_c = node.create_publisher(PoseArray, 'contacts', qos) if contacts else None
    deadline = time.monotonic() + 60.0
    while (pub_w.get_subscription_count() < 1
           or (pub_c is not None and pub_c.get_subscription_count() < 1)):
        if time.monotonic() > deadline:
            raise SystemExit('publisher: the node under test never subscribed')
        time.sleep(0.05)
    time.sleep(0.5)  # let the reliable endpoints finish matching
    if pub_c is not None:
        pub_c.publish(_contacts_msg())
        time.sleep(0.2)
    msg = WrenchStamped()
    msg.header.frame_id = 'object'
    n_warm = int(WARMUP * RATE)
    n = n_warm + int(seconds * RATE)
    sent = np.empty((n, 2), np.int64)
    period = 1.0 / RATE
    start = time.monotonic() + 0.01
    for k in range(n):
        target = start + k * period
        delay = target - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        msg.wrench.force.z = -(BASE + STEP * k)
        t = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
        pub_w.publish(msg)
        sent[k] = (k, t)
    time.sleep(0.5)
    np.save(out, sent[n_warm:])
    node.destroy_node()
    rclpy.try_shutdown()


def run_echo(executor):
    """Run the bare echo node: ``external_wrench`` -> ``normal_forces`` = force part."""
    from geometry_msgs.msg import WrenchStamped
    from grasp_friction_node.node import make_executor, spin
    from grasp_friction_node.pipeline import Settings
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64MultiArray
    rclpy.init()
    node = rclpy.create_node('bench_echo')
    qos = QoSProfile(depth=Settings.qos_depth)     # the node's default depth
    pub = node.create_publisher(Float64MultiArray, 'normal_forces', qos)
    out = Float64MultiArray()

    def echo(msg):
        f = msg.wrench.force
        out.data = [f.x, f.y, f.z]
        pub.publish(out)

    node.create_subscription(WrenchStamped, 'external_wrench', echo, qos)
    ex = make_executor(executor)
    ex.add_node(node)
    try:
        spin(ex)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def node_command(executor):
    """Return the command starting the installed node with the params file."""
    exe = Path(sys.executable).parent / 'grasp_friction_node'
    if not exe.exists():
        found = shutil.which('grasp_friction_node')
        if found is None:
            raise SystemExit('grasp_friction_node is not installed (scripts/setup_venv.sh)')
        exe = Path(found)
    cmd = [str(exe), '--executor', executor, '--ros-args', '--params-file', str(PARAMS)]
    return cmd + (['-p', f'objective:={OBJECTIVE}'] if OBJECTIVE else [])


def measure(sut, seconds, env, executor):
    """Run one measurement; return sent ``(k, t_ns)``, answers, CPU per answer [s], diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray
    from grasp_friction_node.node import _WithInfo, make_executor
    import rclpy
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64MultiArray
    if sut == 'echo':
        cmd = [sys.executable, __file__, '--role', 'echo', '--executor', executor]
    else:
        cmd = node_command(executor)
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, 'sent.npy')
        sut_proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
        context = rclpy.Context()
        rclpy.init(context=context)
        node = rclpy.create_node('bench_receiver', context=context)
        got, diag = [], {}
        # with the publisher's sequence number: gaps are answers lost before this process
        answers = node.create_subscription(
            Float64MultiArray, 'normal_forces', _WithInfo(lambda m, info: got.append(
                (time.time_ns(), tuple(m.data), info['publication_sequence_number']))),
            QoSProfile(depth=100))

        def on_diag(msg):
            for st in msg.status:
                if st.hardware_id == '/grasp_friction_node':
                    diag.update({kv.key: kv.value for kv in st.values})

        node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
        if executor == 'single':
            # wakes spin_once() at 10 Hz: its spin_once(timeout) builds a timer on every call
            node.create_timer(0.1, lambda: None)
            timeout = None
        else:
            timeout = 0.1   # the EventsExecutor waits for this without a timer
        ex = make_executor(executor, context)
        ex.add_node(node)
        # the answers must be matched before the wrenches start: a late reliable subscriber
        # misses what was published before it was discovered
        deadline = time.monotonic() + 60.0
        while not answers.get_publisher_count() and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 0.5   # let the reliable endpoints finish matching
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        pub_cmd = [sys.executable, __file__, '--role', 'publisher', '--seconds', str(seconds),
                   '--out', out] + (['--contacts'] if sut == 'node' else [])
        pub_proc = subprocess.Popen(pub_cmd, env=env)
        try:
            cpu0 = None
            while pub_proc.poll() is None:
                ex.spin_once(timeout_sec=timeout)
                if cpu0 is None and got:   # start-up done: the answers have begun
                    cpu0, n0 = _cpu_seconds(sut_proc.pid), len(got)
            # CPU per answer while answering (start-up and discovery left out)
            cpu = (_cpu_seconds(sut_proc.pid) - cpu0) / max(1, len(got) - n0) \
                if cpu0 is not None else float('nan')
            end = time.monotonic() + 1.5   # the last answers and one more diagnostics report
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=timeout)
        finally:
            sut_proc.send_signal(signal.SIGINT)
            try:
                sut_proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                sut_proc.kill()
                sut_proc.wait()
            ex.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=context)
        if pub_proc.returncode != 0:
            raise SystemExit(f'publisher failed with {pub_proc.returncode}')
        sent = np.load(out)
    return sent, got, cpu, diag


def _cpu_seconds(pid):
    """Return the CPU time (user + system) process ``pid`` has used so far [s]."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def match(sut, sent, got):
    """Return receipt times [ns] per sent message (-1 if unanswered) and the match error."""
    ks = sent[:, 0]
    recv = np.full(len(sent), -1, np.int64)
    if not got:
        return recv, 0.0
    t = np.array([g[0] for g in got], np.int64)
    data = np.array([g[1] for g in got], float)
    if sut == 'echo':
        value = -data[:, 2]
        expect = BASE + STEP * ks
    else:
        from grasp_friction_node import Grasp
        from grasp_friction_node.pipeline import Settings
        s = Settings()
        grasp = Grasp(P2, N2)
        expect, warm = np.empty(len(ks)), None
        for i, k in enumerate(ks):   # warm-started along the sequence, as in the node
            r = grasp.min_normal_forces(
                load(k), s.mu, safety_factor=s.safety_factor, min_force=s.min_normal_force,
                max_force=s.max_normal_force, objective=OBJECTIVE or s.objective,
                warm_start=warm)
            expect[i], warm = r.normal_forces.sum(), r.warm_start
        value = data.sum(axis=1)
    order = np.argsort(expect)
    idx = np.clip(np.searchsorted(expect[order], value), 1, len(ks) - 1)
    left, right = order[idx - 1], order[idx]
    pick = np.where(np.abs(expect[left] - value) <= np.abs(expect[right] - value), left, right)
    err = np.abs(expect[pick] - value)
    spacing = np.min(np.diff(np.sort(expect)))
    ok = err < 0.25 * spacing  # answers to warm-up messages fall outside the table
    for i in np.flatnonzero(ok):
        j = pick[i]
        if recv[j] < 0:
            recv[j] = t[i]
    return recv, float(err[ok].max() / spacing) if ok.any() else 0.0


def main(argv=None):
    """Parse the arguments; run a role, or the whole benchmark and print its table."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seconds', type=float, default=10.0, help='measured seconds per run')
    ap.add_argument('--rounds', type=int, default=1, help='echo/node pairs to run per executor')
    ap.add_argument('--executor', choices=['events', 'single', 'both'], default='both',
                    help='executor of every process (both: each in turn; default)')
    ap.add_argument('--role', choices=['bench', 'publisher', 'echo'], default='bench')
    ap.add_argument('--out', help=argparse.SUPPRESS)
    ap.add_argument('--contacts', action='store_true', help=argparse.SUPPRESS)
    ap.add_argument('--json', help='also write the rows to this JSON file')
    ap.add_argument('--objective', choices=['sum', 'max', 'equal'],
                    help="the node's objective (default: the params file's)")
    args = ap.parse_args(argv)
    global OBJECTIVE
    OBJECTIVE = args.objective
    if args.role == 'publisher':
        return run_publisher(args.seconds, args.out, args.contacts)
    if args.role == 'echo':
        return run_echo('events' if args.executor == 'both' else args.executor)
    executors = ['events', 'single'] if args.executor == 'both' else [args.executor]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_DOMAIN_ID=os.environ.get('BENCH_DOMAIN_ID', str(random.randint(120, 200))))
    os.environ.update(env)
    rows = []
    load_before = os.getloadavg()
    for _ in range(args.rounds):
        for executor in executors:
            for sut in ('echo', 'node'):
                rows.append(_row(sut, executor, *measure(sut, args.seconds, env, executor)))
    load_after = os.getloadavg()
    echo_median = {e: float(np.median([r['median_ms'] for r in rows
                                       if r['sut'] == 'echo' and r['executor'] == e]))
                   for e in executors}
    for r in rows:
        if r['sut'] == 'node':
            r['above_echo_ms'] = r['median_ms'] - echo_median[r['executor']]
    print(f'{args.seconds:g} s at {RATE:g} Hz per run, ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}, '
          f'{os.cpu_count()} CPUs, load average (1/5/15 min) '
          f'{"/".join(f"{x:.2f}" for x in load_before)} before and '
          f'{"/".join(f"{x:.2f}" for x in load_after)} after')
    print('| executor | node | sent | answered | median ms | p90 ms | p99 ms | max ms '
          '| median above echo | CPU ms/msg |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    for r in rows:
        above = f"{r['above_echo_ms']:+.3f} ms" if 'above_echo_ms' in r else ''
        print(f"| {r['executor']} | {r['sut']} | {r['sent']} | {r['answered_pct']:.2f} % | "
              f"{r['median_ms']:.3f} | {r['p90_ms']:.3f} | {r['p99_ms']:.3f} | "
              f"{r['max_ms']:.3f} | {above} | {r['cpu_ms_per_msg']:.3f} |")
    print('("median above echo": against the median of the echo medians of the same executor)')
    for r in rows:
        if r['node_counters']:
            print(f"node's own counters ({r['executor']}):",
                  ', '.join(f'{k} {v}' for k, v in r['node_counters'].items()))
    for r in rows:
        if r['sut'] == 'node':
            missed = [k for k, limit in TARGETS.items()
                      if (r[k] < limit if k == 'answered_pct' else r[k] > limit)]
            print(f"targets ({r['executor']}): "
                  + ('met' if not missed else 'not met: ' + ', '.join(missed)))
    if args.json:
        Path(args.json).write_text(json.dumps(
            {'load_average_before': load_before, 'load_average_after': load_after,
             'rows': rows}, indent=2))
    return 0


def _row(sut, executor, sent, got, cpu, diag):
    """Return one table row from :func:`measure`'s results."""
    recv, rel_err = match(sut, sent, got)
    answered = recv >= 0
    lat = (recv[answered] - sent[answered, 1]) * 1e-6

    def stat(f):
        return float(f(lat)) if lat.size else float('nan')

    return {
        'executor': executor, 'sut': sut, 'sent': int(len(sent)),
        'answered': int(answered.sum()), 'answered_pct': 100.0 * answered.mean(),
        'median_ms': stat(np.median), 'p90_ms': stat(lambda x: np.percentile(x, 90)),
        'p99_ms': stat(lambda x: np.percentile(x, 99)), 'max_ms': stat(np.max),
        'match_error': rel_err,
        # answers that reached this process, and those lost on the way (sequence gaps)
        'answers_received': len(got),
        'answers_lost': int(sum(max(0, b[2] - a[2] - 1) for a, b in zip(got, got[1:]))),
        # CPU of the process under test per answer, from its first answer to the last wrench
        'cpu_ms_per_msg': 1e3 * cpu,
        'node_counters': {k: diag[k] for k in COUNTERS if k in diag}}


if __name__ == '__main__':
    sys.exit(main())
