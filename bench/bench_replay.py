"""
Benchmark the bag replay end to end (read, solve, write) against per-message loops.

Usage: ``.venv/bin/python bench/bench_replay.py [--scenario gentle|demo|both]
[--seconds S] [--demo-seconds S] [--wrench-rate HZ] [--contacts-rate HZ] [--repeat N]
[--slow-seconds S]`` (about 1 to 2 minutes at the defaults on a 2-core machine).

Two recordings of the demo's motion (lift, shake, tilt) with a 1 kHz wrench and
100 Hz contacts, where every message answers one pair under the node's rule (so
20 s give 22 000 pairs): ``gentle`` (tilt 20 deg, shake 3 m/s^2: every pair
feasible) and ``demo`` (the demo's tilt 50 deg, shake 8 m/s^2: about one pair in ten
infeasible, each solved one by one as the node does). ``--tilt`` and
``--shake`` replace both with one custom scenario. Rows, wall time, the best of
``--repeat`` runs (the demo scenario's slow replay rows run once):

- ``replay`` (mcap and sqlite3): ``grasp_friction_node.replay.replay``, the node's
  pipeline with batched solves, writing the node's four outputs per pair;
- ``replay, pipeline solves``: the same with ``batch=False``, every pair solved by the
  pipeline itself (single-grasp solves with basis reuse and warm start, as the node);
- ``per-message loop``: the plain single-grasp API on every message: read,
  deserialise, convert (messages.py), pair with the latest other message,
  ``Grasp(points, normals).min_normal_forces(...)``, build and serialise the four
  outputs with messages.py and rosbags, write;
- ``batched solve only``: ``Grasp(...).min_normal_forces`` on every wrench of the bag in
  one batch (the solver's share of the replay);
- ``read only`` and ``write only``: rosbags' own per-message floor for the same bag
  (``Reader.messages`` + ``deserialize_cdr``; ``Writer.write`` of pre-serialised
  messages), which the replay avoids with fixed-layout decoding and batched writes.
"""

import argparse
from dataclasses import replace
import datetime
import os
from pathlib import Path
import shutil
import sys
import tempfile
import time

from grasp_friction_node import Grasp
from grasp_friction_node import messages as gm
from grasp_friction_node.pipeline import Settings
from grasp_friction_node.replay import NORMAL_FORCES_MSGTYPE, replay, WRENCH_MSGTYPE
from grasp_friction_node.scenario import generate, write_bag
import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores


def per_message_loop(bag, out, settings):
    """Replay ``bag`` message by message with the single-grasp API; return pairs written."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = gm.MessageTypes.from_typestore(ts)
    layout = gm.normal_forces_layout(types, settings.joint_names)
    mu = settings.mu
    pairs = 0
    contacts = load = None
    with Reader(bag) as reader, Writer(out, version=9,
                                       storage_plugin=StoragePlugin.MCAP) as writer:
        c_forces = writer.add_connection('/normal_forces', NORMAL_FORCES_MSGTYPE, typestore=ts)
        c_fric = [writer.add_connection(f'/friction_wrench/finger_{i + 1}', WRENCH_MSGTYPE,
                                        typestore=ts) for i in range(3)]
        for conn, t_ns, raw in reader.messages():
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == '/contacts':
                contacts = gm.contacts_from_pose_array(msg)
            else:
                load = gm.wrench_from_msg(msg)
            if contacts is None or load is None:
                continue
            res = Grasp(contacts.points, contacts.normals).min_normal_forces(
                load.wrench, mu, safety_factor=settings.safety_factor,
                min_force=settings.min_normal_force, max_force=settings.max_normal_force,
                objective=settings.objective)
            header = gm.build_header(types, max(contacts.stamp_ns, load.stamp_ns),
                                     contacts.frame_id)
            writer.write(c_forces, t_ns, ts.serialize_cdr(
                gm.build_normal_forces(types, layout, res.normal_forces),
                NORMAL_FORCES_MSGTYPE))
            for i in range(3):
                writer.write(c_fric[i], t_ns, ts.serialize_cdr(
                    gm.build_wrench_stamped(types, header, res.friction_wrenches[i]),
                    WRENCH_MSGTYPE))
            pairs += 1
    return pairs


def head(sc, seconds):
    """Return the first ``seconds`` of a scenario (same motion, fewer samples)."""
    cut = sc.stamps_ns[0] + int(seconds * 1e9)
    keep = sc.stamps_ns < cut
    return replace(sc, stamps_ns=sc.stamps_ns[keep], wrenches=sc.wrenches[keep],
                   tilt=sc.tilt[keep], contacts_stamps_ns=sc.contacts_stamps_ns[
                       sc.contacts_stamps_ns < cut])


def read_only(bag):
    """Read and deserialise every message; return the count."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    n = 0
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            ts.deserialize_cdr(raw, conn.msgtype)
            n += 1
    return n


def write_only(out, pairs):
    """Write ``4 * pairs`` pre-serialised output messages; return ``pairs``."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = gm.MessageTypes.from_typestore(ts)
    forces = bytes(ts.serialize_cdr(gm.build_normal_forces(
        types, gm.normal_forces_layout(types, ('a', 'b', 'c')), [1.0, 2.0, 3.0]),
        NORMAL_FORCES_MSGTYPE))
    fric = bytes(ts.serialize_cdr(gm.build_wrench_stamped(
        types, gm.build_header(types, 1, 'object'), np.arange(6.0)), WRENCH_MSGTYPE))
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = [writer.add_connection('/normal_forces', NORMAL_FORCES_MSGTYPE, typestore=ts)]
        conns += [writer.add_connection(f'/f{i}', WRENCH_MSGTYPE, typestore=ts)
                  for i in range(3)]
        for k in range(pairs):
            writer.write(conns[0], k, forces)
            writer.write(conns[1], k, fric)
            writer.write(conns[2], k, fric)
            writer.write(conns[3], k, fric)
    return pairs


def solve_only(sc, settings):
    """Batch-solve every wrench of the scenario with its fixed grasp; return the count."""
    c = sc.points, sc.normals
    n = len(sc.wrenches)
    grasp = Grasp(np.broadcast_to(c[0], (n, 3, 3)), np.broadcast_to(c[1], (n, 3, 3)))
    grasp.min_normal_forces(sc.wrenches, settings.mu, safety_factor=settings.safety_factor,
                            min_force=settings.min_normal_force,
                            max_force=settings.max_normal_force, objective=settings.objective)
    return n


def best_of(repeat, fn):
    """Return ``(best seconds, result)`` over ``repeat`` calls of ``fn(run_index)``."""
    best, result = float('inf'), None
    for k in range(repeat):
        t0 = time.perf_counter()
        result = fn(k)
        best = min(best, time.perf_counter() - t0)
    return best, result


def run_scenario(name, args, tilt, shake, seconds, repeat_replay, settings, tmp):
    """Return the table rows ``(path, messages, pairs, seconds)`` of one scenario."""
    sc = generate(duration=seconds, rate=args.wrench_rate, contacts_rate=args.contacts_rate,
                  tilt_deg=tilt, shake_accel=shake)
    bags = {}
    for storage in ('mcap', 'sqlite3'):
        bags[storage] = tmp / f'{name}_in_{storage}'
        write_bag(sc, bags[storage], storage=storage)

    def out(label, k):
        path = tmp / f'{name}_{label}_{k}'
        shutil.rmtree(path, ignore_errors=True)
        return path

    rows = []
    info = {}
    for storage in ('mcap', 'sqlite3'):
        sec, s = best_of(repeat_replay, lambda k, st=storage: replay(
            bags[st], out(f'replay_{st}', k)))
        assert s.batched > 0, 'the batched path was not used'
        rows.append((f'replay, batched solves ({storage})', s.messages, s.pairs, sec))
        info = {'pairs': s.pairs, 'single': s.single, 'infeasible': s.infeasible}
    slow = bags['mcap']
    slow_s = seconds
    if 0 < args.slow_seconds < seconds:
        slow = tmp / f'{name}_in_slow'
        slow_s = args.slow_seconds
        write_bag(head(sc, args.slow_seconds), slow)
    part = f'first {slow_s:g} s' if slow_s < seconds else 'all'
    sec, s = best_of(repeat_replay, lambda k: replay(slow, out('pipe', k), batch=False))
    rows.append((f'replay, pipeline one by one ({part})', s.messages, s.pairs, sec))
    sec, pairs = best_of(repeat_replay, lambda k: per_message_loop(slow, out('loop', k),
                                                                   settings))
    rows.append((f'per-message loop, single-grasp API ({part})', s.messages, pairs, sec))
    sec, n = best_of(args.repeat, lambda k: solve_only(sc, settings))
    rows.append(('batched solve only, one per wrench (library)', 0, n, sec))
    sec, n = best_of(args.repeat, lambda k: read_only(bags['mcap']))
    rows.append(('rosbags read + deserialise only (mcap)', n, 0, sec))
    sec, p = best_of(args.repeat, lambda k: write_only(out('write', k), rows[0][2]))
    rows.append(('rosbags write, 4 outputs per pair, only (mcap)', 0, p, sec))
    return rows, info


def print_rows(rows):
    """Print one markdown table."""
    print(f"| {'path':<48} | {'messages':>8} | {'pairs':>6} | {'time [s]':>8} | "
          f"{'pairs/s':>8} | {'messages/s':>10} |")
    print(f"|{'-' * 50}|{'-' * 9}:|{'-' * 7}:|{'-' * 9}:|{'-' * 9}:|{'-' * 11}:|")
    for name, msgs, pairs, sec in rows:
        pps = f'{pairs / sec:,.0f}' if pairs else ''
        mps = f'{msgs / sec:,.0f}' if msgs else ''
        print(f'| {name:<48} | {msgs or "":>8} | {pairs or "":>6} | {sec:8.3f} | {pps:>8} | '
              f'{mps:>10} |')


def main(argv=None):
    """Run the benchmark and print one table per scenario."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenario', choices=('gentle', 'demo', 'both'), default='both')
    parser.add_argument('--seconds', type=float, default=20.0,
                        help='gentle recording length [s] (default 20)')
    parser.add_argument('--demo-seconds', type=float, default=1.5,
                        help='demo recording length [s] (default 1.5: its infeasible '
                             'pairs are solved one by one)')
    parser.add_argument('--wrench-rate', type=float, default=1000.0, help='[Hz]')
    parser.add_argument('--contacts-rate', type=float, default=100.0, help='[Hz]')
    parser.add_argument('--tilt', type=float, default=None,
                        help='custom scenario: tilt [deg] (replaces the two above)')
    parser.add_argument('--shake', type=float, default=None,
                        help='custom scenario: shake peak [m/s^2]')
    parser.add_argument('--repeat', type=int, default=5, help='runs per row (best kept)')
    parser.add_argument('--slow-seconds', type=float, default=1.0,
                        help='run the two one-by-one rows on the first S seconds of the '
                             'recording only (default 1; 0: all of it)')
    args = parser.parse_args(argv)

    if args.tilt is not None or args.shake is not None:
        scenarios = [('custom', 50.0 if args.tilt is None else args.tilt,
                      8.0 if args.shake is None else args.shake, args.seconds, args.repeat)]
    else:
        scenarios = []
        if args.scenario in ('gentle', 'both'):
            scenarios.append(('gentle', 20.0, 3.0, args.seconds, args.repeat))
        if args.scenario in ('demo', 'both'):
            scenarios.append(('demo', 50.0, 8.0, args.demo_seconds, 1))
    settings = Settings()
    now = datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')
    load = os.getloadavg()
    print(f'{now}; load average before {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; Python '
          f'{sys.version.split()[0]}, numpy {np.__version__}; wrench {args.wrench_rate:g} Hz, '
          f'contacts {args.contacts_rate:g} Hz; best of {args.repeat} (replay rows of the '
          'demo scenario: 1 run)')
    tmp = Path(tempfile.mkdtemp(prefix='bench_replay_'))
    try:
        for name, tilt, shake, seconds, repeat in scenarios:
            rows, info = run_scenario(name, args, tilt, shake, seconds, repeat, settings, tmp)
            print()
            print(f'{name}: {seconds:g} s, tilt {tilt:g} deg, shake {shake:g} m/s^2; '
                  f"{info['pairs']} pairs, {info['infeasible']} infeasible; "
                  f"{info['pairs'] - info['single']} answered from the batch, "
                  f"{info['single']} solved by the pipeline one by one (best effort, as the "
                  'node)')
            print()
            print_rows(rows)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load = os.getloadavg()
    print(f'\nload average after {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
