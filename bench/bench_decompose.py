#!/usr/bin/env python3
"""
Benchmark: the paper's decomposition against the Holzmann–McCarthy 6x6 solve.

Prints one table; every ratio compares rows measured in this same run (against the
first row of its group, the one-shot ``decompose``). Single grasps
are timed from raw points, normals and wrench to the three friction wrenches (median of
many samples, interleaved round by round so that a change of machine load hits every
row alike); batches from raw arrays of 100 000 grasps (best of a few runs each). Each
speed is given in wall-clock time and in the CPU time of the thread (``thread_time``,
which leaves out the time other processes hold the core: steadier on a loaded machine).

Usage: ``.venv/bin/python bench/bench_decompose.py [--batch 100000] [--quick]``
"""

import argparse
import os
import platform
import statistics
import time

from grasp_friction_node import decompose, Grasp, reference
import numpy as np


def timed(fn, inner):
    """Wall and thread-CPU time of ``inner`` calls of ``fn`` [s]."""
    t0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(inner):
        fn()
    return time.perf_counter() - t0, time.thread_time() - c0


def interleaved(fns, rounds, inner, reduce):
    """Per-call ``(wall, cpu)`` of each function, ``reduce`` over interleaved rounds."""
    samples = [[] for _ in fns]
    for _ in range(rounds):
        for s, fn in zip(samples, fns):
            s.append(timed(fn, inner))
    return [tuple(reduce(x[k] for x in s) / inner for k in (0, 1)) for s in samples]


def random_batch(rng, n):
    """Draw generic grasps: contacts around a sphere, normals tilted from the inward radial."""
    p = rng.normal(size=(n, 3, 3))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    nrm = -p + 0.6 * rng.normal(size=(n, 3, 3))
    return p, nrm, rng.normal(size=(n, 6))


def main(argv=None):
    """Run the benchmark and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--batch', type=int, default=100_000)
    ap.add_argument('--quick', action='store_true', help='fewer repeats (smoke test)')
    ap.add_argument('--interleave-batches', action='store_true',
                    help='time the batch rows round by round too (each run then follows '
                         'the others: colder caches and allocator)')
    args = ap.parse_args(argv)
    rng = np.random.default_rng(7)
    load0 = os.getloadavg()[0]
    P, N, W = random_batch(rng, args.batch)
    p, n, w = P[0], N[0], W[0]
    np.testing.assert_allclose(Grasp(p, n).decompose(w), reference.decompose(p, n, w),
                               atol=1e-9)
    np.testing.assert_allclose(reference.decompose_one(p, n, w), reference.decompose(p, n, w),
                               atol=1e-9)

    np.testing.assert_allclose(decompose(p, n, w), reference.decompose(p, n, w), atol=1e-9)
    np.testing.assert_allclose(decompose(P[:1000], N[:1000], W[:1000]),
                               Grasp(P[:1000], N[:1000]).decompose(W[:1000]), rtol=0, atol=0)

    g = Grasp(p, n)
    single = interleaved([lambda: decompose(p, n, w),
                          lambda: Grasp(p, n).decompose(w),
                          lambda: reference.decompose(p, n, w),
                          lambda: reference.decompose_one(p, n, w),
                          lambda: g.decompose(w)],
                         20 if args.quick else 200, 50, statistics.median)
    G, _ = reference.tangent_force_matrix(P, N)
    # batches: each its own best of a few runs, one after the other (each in its steady
    # state: interleaved, a 30 MB peer run leaves the allocator and caches to the next)
    fns = [lambda: decompose(P, N, W), lambda: Grasp(P, N).decompose(W),
           lambda: reference.decompose(P, N, W), lambda: np.linalg.solve(G, W[..., None])]
    rounds = 2 if args.quick else 7
    if args.interleave_batches:
        batch = interleaved(fns, rounds, 1, min)
    else:
        batch = [interleaved([fn], rounds, 1, min)[0] for fn in fns]
    load1 = os.getloadavg()[0]

    nb = args.batch
    rows = []
    names = ['one grasp: decompose(p, n, w)',
             'one grasp: Grasp(p, n).decompose(w)',
             'one grasp: HM, numpy-vectorised build + solve',
             'one grasp: HM, Python-float build + solve',
             'one grasp: g.decompose(w) only (basis reused)']
    for name, t in zip(names, single):
        rows.append((name, [f'{t[k] * 1e6:.1f} µs' for k in (0, 1)],
                     [f'{t[k] / single[0][k]:.2f}' for k in (0, 1)]))
    names = [f'batch {nb}: decompose(P, N, W)', f'batch {nb}: Grasp(P, N).decompose(W)',
             f'batch {nb}: HM build + batched solve',
             f'batch {nb}: batched numpy.linalg.solve alone']
    for name, t in zip(names, batch):
        rows.append((name, [f'{nb / t[k] / 1e6:.2f} M/s' for k in (0, 1)],
                     [f'{t[k] / batch[0][k]:.2f}' for k in (0, 1)]))

    print(f'grasp_friction_node decomposition benchmark — {platform.processor() or "cpu"}, '
          f'Python {platform.python_version()}, numpy {np.__version__}, '
          f'load average {load0:.2f} -> {load1:.2f}')
    print('(ratio: time of the row / time of our row in the same group; >1 means ours is '
          'faster; wall clock, then thread CPU time)')
    width = max(len(r[0]) for r in rows)
    print(f'| {"case":<{width}} | {"wall":>10} | ratio | {"CPU":>10} | ratio |')
    print(f'|{"-" * (width + 2)}|{"-" * 12}|-------|{"-" * 12}|-------|')
    for name, val, ratio in rows:
        print(f'| {name:<{width}} | {val[0]:>10} | {ratio[0]:>5} | {val[1]:>10} | {ratio[1]:>5} |')


if __name__ == '__main__':
    main()
