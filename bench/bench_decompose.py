#!/usr/bin/env python3
"""
Benchmark: the paper's decomposition against the Holzmann–McCarthy 6x6 solve.

Prints one table; every ratio compares rows measured in this same run. Single grasps
are timed from raw points, normals and wrench to the three friction wrenches (median of
many runs); batches from raw arrays of 100 000 grasps (best of a few runs).

Usage: ``.venv/bin/python bench/bench_decompose.py [--batch 100000] [--quick]``
"""

import argparse
import platform
import statistics
import time

from grasp_friction_node import Grasp, reference
import numpy as np


def median_us(fn, repeat, inner=50):
    """Median over ``repeat`` samples of the mean time of ``inner`` calls [µs]."""
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        samples.append((time.perf_counter() - t0) / inner * 1e6)
    return statistics.median(samples)


def best_s(fn, repeat):
    """Best wall time of ``repeat`` calls [s]."""
    best = float('inf')
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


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
    args = ap.parse_args(argv)
    rng = np.random.default_rng(7)
    reps = 20 if args.quick else 200
    P, N, W = random_batch(rng, args.batch)
    p, n, w = P[0], N[0], W[0]
    np.testing.assert_allclose(Grasp(p, n).decompose(w), reference.decompose(p, n, w),
                               atol=1e-9)

    rows = []
    t_ours = median_us(lambda: Grasp(p, n).decompose(w), reps)
    t_hm_np = median_us(lambda: reference.decompose(p, n, w), reps)
    t_hm_py = median_us(lambda: reference.decompose_one(p, n, w), reps)
    g = Grasp(p, n)
    t_reuse = median_us(lambda: g.decompose(w), reps)
    rows.append(('one grasp: Grasp(p, n).decompose(w)', f'{t_ours:.1f} µs', '1.00'))
    rows.append(('one grasp: HM, numpy-vectorised build + solve', f'{t_hm_np:.1f} µs',
                 f'{t_hm_np / t_ours:.2f}'))
    rows.append(('one grasp: HM, Python-float build + solve', f'{t_hm_py:.1f} µs',
                 f'{t_hm_py / t_ours:.2f}'))
    rows.append(('one grasp: decompose only (basis reused)', f'{t_reuse:.1f} µs',
                 f'{t_reuse / t_ours:.2f}'))

    b_ours = best_s(lambda: Grasp(P, N).decompose(W), 2 if args.quick else 5)
    b_hm = best_s(lambda: reference.decompose(P, N, W), 2 if args.quick else 5)
    G, _ = reference.tangent_force_matrix(P, N)
    b_solve = best_s(lambda: np.linalg.solve(G, W[..., None]), 2 if args.quick else 5)
    nb = args.batch
    rows.append((f'batch {nb}: Grasp(P, N).decompose(W)', f'{nb / b_ours / 1e6:.2f} M/s', '1.00'))
    rows.append((f'batch {nb}: HM build + batched solve', f'{nb / b_hm / 1e6:.2f} M/s',
                 f'{b_hm / b_ours:.2f}'))
    rows.append((f'batch {nb}: batched numpy.linalg.solve alone', f'{nb / b_solve / 1e6:.2f} M/s',
                 f'{b_solve / b_ours:.2f}'))

    print(f'grasp_friction_node decomposition benchmark — {platform.processor() or "cpu"}, '
          f'Python {platform.python_version()}, numpy {np.__version__}')
    print('(speed ratio column: time of the row / time of our row in the same group; '
          '>1 means ours is faster)')
    width = max(len(r[0]) for r in rows)
    print(f'| {"case":<{width}} | {"speed":>12} | ratio |')
    print(f'|{"-" * (width + 2)}|{"-" * 14}|-------|')
    for name, val, ratio in rows:
        print(f'| {name:<{width}} | {val:>12} | {ratio:>5} |')


if __name__ == '__main__':
    main()
