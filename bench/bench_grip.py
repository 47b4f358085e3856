"""
Benchmark of the minimum-normal-force solver (grip.py, _socp.py); prints one table.

Rows (all in the same run, so the ratios are comparable):

- one grasp, cold: ``grasp.min_normal_forces(load, mu)`` without a warm start, a new load
  each call (the grasp object and its basis exist, as in the node);
- one grasp, warm: the same, warm-started from the previous call, the load drifting by
  0.1 % of its force per call in a fixed random direction (a 1 kHz loop); the first call
  of each sequence is excluded. (Not along the load itself: the problem is homogeneous,
  so along a scaling of the load the forces are linear and the warm start's first-order
  prediction exact.)
- both again with ``required_mu`` read (it is solved on first access);
- both again with ``objective='max'`` (the least largest force, then the least total);
- best efforts, cold and warm: loads that the grasp cannot hold within a 20 N limit;
- Clarabel called directly on the reduced problem (3 variables, 3 cones; set-up + solve;
  its matrix, which depends on the grasp only, built once per grasp in CSC form);
- Clarabel with one solver per grasp, each load passed by ``update(b=...)`` (the structure
  reused, the iterates not: a cold solve, and the strongest way to call it on many loads);
- CVXPY + Clarabel on the full formulation (9 unknowns, parametrised, canonicalised once);
- a batch of grasps (default 100 000) in one call, its feasible members alone (a batch
  with nothing to do for best efforts) and its infeasible members alone (best efforts only).

The one-grasp rows and the references are measured in ``--rounds`` interleaved rounds (each
round runs every row once): the table gives each row's median in its best round, the
range of its medians over the rounds, and its mean in the best round (what a planner
calling it on many grasps pays). The machine switches between spells of different speed within a
minute; a spell then hits every row of a round alike, and the best round is the least
disturbed (as ``timeit`` takes the least of its repeats). Ratios are of best rounds.

Usage: ``python bench/bench_grip.py [--batch 100000] [--grasps 40] [--repeat 200]
[--rounds 3]``. Needs the test extras (cvxpy, clarabel, scipy) for the reference rows.

"""

import argparse
import math
import time

from grasp_friction_node import Grasp
import numpy as np


def random_grasp(rng):
    """Draw a well-conditioned generic grasp: contacts on a sphere, normals tilted inward."""
    while True:
        p = rng.normal(size=(3, 3))
        p = 0.05 * p / np.linalg.norm(p, axis=1, keepdims=True)
        n = -p / 0.05 + 0.4 * rng.normal(size=(3, 3))
        try:
            g = Grasp(p, n)
        except Exception:
            continue
        if g.margin > 1e-2:
            return g


def holdable_load(rng, g, spread=0.3):
    """Draw a load the contacts can resist (minus friction-free contact forces) plus noise."""
    c = rng.uniform(0.5, 2.0, size=3)
    return -(c @ g.nu) + spread * rng.normal(size=6) * np.r_[1, 1, 1, 0.05, 0.05, 0.05]


def median_us(times):
    """Median and mean [µs] of ``times`` [s]."""
    return 1e6 * float(np.median(times)), 1e6 * float(np.mean(times))


def drift(rng, load, rate=1e-3):
    """Draw a fixed random direction of drift: ``rate`` of the load's force per call."""
    v = rng.normal(size=6) * np.r_[1, 1, 1, 0.05, 0.05, 0.05]
    return rate * np.linalg.norm(load[:3]) * v / np.linalg.norm(v[:3])


def bench_single(grasps, loads, drifts, mu, repeat, read_required=False, objective='sum'):
    """Median [µs] of cold calls and of warm calls on a drifting load."""
    cold, warm = [], []
    for g, ld, d in zip(grasps, loads, drifts):
        for r in range(repeat // 10):
            load = ld * (1.0 + 0.01 * r)
            t = time.perf_counter()
            res = g.min_normal_forces(load, mu, objective=objective)
            if read_required:
                res.required_mu
            cold.append(time.perf_counter() - t)
        res = g.min_normal_forces(ld, mu, objective=objective)
        prev = res.warm_start
        for r in range(repeat):
            load = ld + r * d
            t = time.perf_counter()
            res = g.min_normal_forces(load, mu, warm_start=prev, objective=objective)
            if read_required:
                res.required_mu
            dt = time.perf_counter() - t
            prev = res.warm_start
            if r:
                warm.append(dt)
    return median_us(cold), median_us(warm)


def infeasible_loads(rng, grasps, mu, max_force):
    """Draw, per grasp, a load that it cannot hold within ``max_force`` (None if none found)."""
    out = []
    for g in grasps:
        load = None
        for _ in range(50):
            ld = holdable_load(rng, g, spread=3.0)
            if g.min_normal_forces(ld, mu, max_force=max_force).status == 'infeasible':
                load = ld
                break
        out.append(load)
    return out


def bench_best_effort(grasps, loads, drifts, mu, max_force, repeat):
    """Median [µs] of best efforts: cold (a new load each call) and warm (drifting 0.1 %)."""
    cold, warm = [], []
    for g, ld, d in zip(grasps, loads, drifts):
        if ld is None:
            continue
        for r in range(5):
            t = time.perf_counter()
            g.min_normal_forces(ld * (1.0 + 0.01 * r), mu, max_force=max_force)
            cold.append(time.perf_counter() - t)
        prev = g.min_normal_forces(ld, mu, max_force=max_force).warm_start
        for r in range(1, repeat):
            t = time.perf_counter()
            res = g.min_normal_forces(ld + r * d, mu, max_force=max_force,
                                      warm_start=prev)
            warm.append(time.perf_counter() - t)
            prev = res.warm_start
    return median_us(cold), median_us(warm)


def bench_clarabel(grasps, loads, mu):
    """
    Median [µs] of Clarabel on the reduced problem: a new solver per load, and one per grasp.

    ``s = b - A x`` in three 3-D cones ``(mu N_i, g_i + G_i N)``. ``A`` depends on the grasp
    only: built once per grasp in CSC form; ``b = M load`` (``M`` per grasp) is computed
    inside the timing, as a user would; ``P = 0`` is built once. The first figure makes a
    new solver per load; the second keeps one per grasp and passes each load by
    ``update(b=...)`` (Clarabel reuses the problem's structure; its iterates start afresh,
    so this is a cold solve too). Default settings (tolerances 1e-8); the third figure is
    the largest relative difference of its forces from ours.
    """
    import clarabel
    from scipy import sparse
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    P = sparse.csc_matrix((3, 3))
    q = np.ones(3)
    cones = [clarabel.SecondOrderConeT(3)] * 3
    rows, ptr = np.tile(np.arange(9), 3), np.arange(0, 28, 9)
    slots = [1, 2, 4, 5, 7, 8]
    fresh, kept, diff = [], [], 0.0
    for g, ld in zip(grasps, loads):
        _, GG = g.friction_affine(ld)
        A = np.zeros((9, 3))
        for i in range(3):
            A[3 * i, i] = -mu
            A[3 * i + 1:3 * i + 3] = -GG[i]
        A = sparse.csc_matrix((A.T.ravel(), rows, ptr), (9, 3))   # CSC of a dense block
        # the load's friction is linear in the load: b = M load
        M = np.stack([g.friction_affine(e)[0].ravel() for e in np.eye(6)], axis=1)
        b = np.zeros(9)
        b[slots] = M @ ld
        solver = clarabel.DefaultSolver(P, q, A, b, cones, settings)
        solver.solve()
        for r in range(5):
            load = ld * (1 + 0.01 * r)
            t = time.perf_counter()
            b = np.zeros(9)
            b[slots] = M @ load
            x1 = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve().x
            fresh.append(time.perf_counter() - t)
            t = time.perf_counter()
            b = np.zeros(9)
            b[slots] = M @ load
            solver.update(b=b)
            x2 = solver.solve().x
            kept.append(time.perf_counter() - t)
            ours = g.min_normal_forces(load, mu)
            if ours.status == 'optimal':
                top = ours.normal_forces.max()
                diff = max(diff, np.abs(np.array(x1) - ours.normal_forces).max() / top,
                           np.abs(np.array(x2) - ours.normal_forces).max() / top)
    return median_us(fresh), median_us(kept), diff


def bench_cvxpy(grasps, loads, mu):
    import cvxpy as cp
    load = cp.Parameter(6)
    px = [cp.Parameter((3, 3)) for _ in range(3)]
    n = [cp.Parameter(3) for _ in range(3)]
    kn = [cp.Parameter(3) for _ in range(3)]
    tang = [cp.Parameter((3, 3)) for _ in range(3)]
    c = [cp.Variable(3) for _ in range(3)]
    cons = [load[:3] + c[0] + c[1] + c[2] == 0,
            load[3:] + sum(px[i] @ c[i] for i in range(3)) == 0]
    cons += [cp.norm(tang[i] @ c[i]) <= kn[i] @ c[i] for i in range(3)]
    prob = cp.Problem(cp.Minimize(sum(n[i] @ c[i] for i in range(3))), cons)
    times = []
    for g, ld in zip(grasps, loads):
        P, N = g.points, g.normals
        for i in range(3):
            p = P[i]
            px[i].value = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
            n[i].value = N[i]
            kn[i].value = mu * N[i]
            tang[i].value = np.eye(3) - np.outer(N[i], N[i])
        for r in range(3):
            load.value = ld * (1 + 0.01 * r)
            t = time.perf_counter()
            prob.solve(solver='CLARABEL')
            times.append(time.perf_counter() - t)
    return median_us(times)


def bench_batch(B, mu, rng, req_batch=2000):
    base = [random_grasp(rng) for _ in range(64)]
    idx = rng.integers(0, len(base), size=B)
    P = np.stack([base[i].points for i in idx])
    N = np.stack([base[i].normals for i in idx])
    loads = np.stack([holdable_load(rng, base[i]) for i in idx])
    t = time.perf_counter()
    g = Grasp(P, N)
    t_grasp = time.perf_counter() - t
    t = time.perf_counter()
    g.friction_affine(loads)            # the decomposition's basis, cached by the grasp
    t_basis = time.perf_counter() - t
    t = time.perf_counter()
    res = g.min_normal_forces(loads, mu)
    t_solve = time.perf_counter() - t
    ok = res.status == 'optimal'
    feasible = float(np.mean(ok))
    # the same batch without its infeasible members (no best efforts to compute)
    gf = Grasp(P[ok], N[ok])
    gf.friction_affine(loads[ok])
    t = time.perf_counter()
    gf.min_normal_forces(loads[ok], mu)
    t_feas = time.perf_counter() - t
    # and its infeasible members alone (best efforts: the ratio iteration and its polish)
    gi = Grasp(P[~ok], N[~ok])
    gi.friction_affine(loads[~ok])
    t = time.perf_counter()
    gi.min_normal_forces(loads[~ok], mu)
    t_inf = time.perf_counter() - t
    # required_mu (a second, quasi-convex problem, solved on access) on a sub-batch
    b = min(B, req_batch)
    sub = Grasp(P[:b], N[:b])
    sub.friction_affine(loads[:b])
    rs = sub.min_normal_forces(loads[:b], mu)
    t = time.perf_counter()
    rs.required_mu
    t_req = (time.perf_counter() - t) / b
    return t_grasp, t_basis, t_solve, t_req, feasible, (int(ok.sum()), t_feas), \
        (int((~ok).sum()), t_inf)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--batch', type=int, default=100_000)
    ap.add_argument('--grasps', type=int, default=40)
    ap.add_argument('--repeat', type=int, default=200)
    ap.add_argument('--rounds', type=int, default=3)
    ap.add_argument('--mu', type=float, default=1.2)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(1)
    grasps = [random_grasp(rng) for _ in range(args.grasps)]
    loads = [holdable_load(rng, g) for g in grasps]
    drng = np.random.default_rng(3)
    drifts = [drift(drng, ld) for ld in loads]
    ok = sum(g.min_normal_forces(ld, args.mu).status == 'optimal'
             for g, ld in zip(grasps, loads))
    # best efforts: loads the grasps cannot hold within a 20 N limit (as a gripper has)
    bad = infeasible_loads(np.random.default_rng(2), grasps, args.mu, 20.0)
    bad_drifts = [None if ld is None else drift(drng, ld) for ld in bad]
    n_bad = sum(ld is not None for ld in bad)
    names = ['one grasp, cold', 'one grasp, warm', 'one grasp, cold + required_mu',
             'one grasp, warm + required_mu', "one grasp, cold, objective='max'",
             "one grasp, warm, objective='max'", 'best effort (infeasible), cold',
             'best effort (infeasible), warm', 'Clarabel direct, reduced problem',
             'Clarabel, solver per grasp, update(b)', 'CVXPY + Clarabel, full problem']
    rounds = {name: [] for name in names}
    clar_diff = math.nan
    for _ in range(args.rounds):
        out = list(bench_single(grasps, loads, drifts, args.mu, args.repeat))
        out += bench_single(grasps, loads, drifts, args.mu, args.repeat, read_required=True)
        out += bench_single(grasps, loads, drifts, args.mu, args.repeat, objective='max')
        out += bench_best_effort(grasps, bad, bad_drifts, args.mu, 20.0, args.repeat // 4)
        try:
            *clar, diff = bench_clarabel(grasps, loads, args.mu)
            clar_diff = diff if not clar_diff >= diff else clar_diff
            out += [*clar, bench_cvxpy(grasps, loads, args.mu)]
        except ImportError as exc:          # the test extras are not installed
            out += [(math.nan, math.nan)] * 3
            print(f'(reference rows skipped: {exc})')
        for name, us in zip(names, out):
            rounds[name].append(us)
    # each row's best round (least median), its median and mean there
    best = {name: min(v) for name, v in rounds.items()}
    mean = {name: v[1] for name, v in best.items()}
    best = {name: v[0] for name, v in best.items()}
    cold = best['one grasp, cold']
    print(f'grasps: {args.grasps} generic, {ok} feasible at mu = {args.mu}; '
          f'warm: {args.repeat} calls each, load drifting 0.1 %/call; best efforts: '
          f'{n_bad} grasps with a load they cannot hold within max_force = 20 N '
          f'({args.repeat // 4} warm calls each); {args.rounds} interleaved rounds')
    print(f'{"case":38s} {"median µs":>10s} {"rounds: range":>17s} {"vs cold":>8s} '
          f'{"mean µs":>9s}')
    for name in names:
        us, v = best[name], [r[0] for r in rounds[name]]
        print(f'{name:38s} {us:10.1f} {min(v):8.1f}-{max(v):<8.1f} {us / cold:8.2f} '
              f'{mean[name]:9.1f}')
    clar, cvx = best['Clarabel direct, reduced problem'], best['CVXPY + Clarabel, full problem']
    per_round = [c[0] / o[0] for c, o in zip(rounds['Clarabel direct, reduced problem'],
                                             rounds['one grasp, cold'])]
    kept = best['Clarabel, solver per grasp, update(b)']
    print(f'speed-up of cold over Clarabel direct: {clar / cold:.1f}x (per round '
          f'{min(per_round):.1f}-{max(per_round):.1f}x), over CVXPY full: {cvx / cold:.0f}x; '
          f'over Clarabel with its solver kept per grasp: cold {kept / cold:.1f}x, '
          f'warm {kept / best["one grasp, warm"]:.1f}x (Clarabel at its default tolerances: '
          f'forces up to {clar_diff:.1e} of the largest from ours)')
    if args.batch:
        out = bench_batch(args.batch, args.mu, rng)
        t_grasp, t_basis, t_solve, t_req, feas, (nf, t_feas), (ni, t_inf) = out
        B = args.batch
        print(f'batch of {B}: {feas:.1%} feasible')
        print(f'{"  Grasp(points, normals)":38s} {t_grasp:8.3f} s')
        print(f'{"  friction_affine (basis, first call)":38s} {t_basis:8.3f} s')
        print(f'{"  min_normal_forces":38s} {t_solve:8.3f} s  {B / t_solve:10.0f} grasps/s')
        print(f'{"  the feasible members alone":38s} {t_feas:8.3f} s  {nf / t_feas:10.0f} grasps/s'
              f'  ({nf} members)')
        print(f'{"  its infeasible members alone":38s} {t_inf:8.3f} s  {ni / t_inf:10.0f} grasps/s'
              f'  ({ni} members, best efforts)')
        print(f'{"  required_mu on access (2000 members)":38s} {t_req * 1e6:8.0f} µs per member')


if __name__ == '__main__':
    main()
