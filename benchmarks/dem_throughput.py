"""Throughput of the DEM time loop on a 20,000-particle bonded packing (prints, never asserts).

Packing: a jittered triangular lattice with radii uniform in [0.09, 0.18] mm is not space
filling, so instead disks of uniform random radius are placed on a lattice whose spacing
fits the largest pair, then each disk is grown to half its nearest-neighbour distance
(capped at its drawn radius): no locked-in overlaps, every neighbour pair touching or within
a small gap is bonded. Loading: the top row moves down at 0.05 m/s, the bottom row is
fixed, damping 0.7 (a steady loading phase).

Usage: python benchmarks/dem_throughput.py [--particles 20000] [--steps 2000]
"""

from __future__ import annotations

import argparse
import math
import resource
import time

import numba
import numpy as np
from scipy.spatial import cKDTree

from egbm.dem.engine import Simulation
from egbm.dem.testmodels import bonded_pairs


def packing(n, seed=0):
    rng = np.random.default_rng(seed)
    rmin, rmax = 0.09e-3, 0.18e-3
    target = rng.uniform(rmin, rmax, n)
    d = 2 * 0.135e-3
    nx = int(math.sqrt(n * 2 / math.sqrt(3)))
    ny = int(math.ceil(n / nx))
    pos = []
    for r in range(ny):
        x = np.arange(nx) * d + (0.5 * d if r % 2 else 0.0)
        pos.append(np.column_stack([x, np.full(nx, r * d * math.sqrt(3) / 2)]))
    pos = np.concatenate(pos)[:n] + rng.uniform(-0.05, 0.05, (n, 2)) * d
    tree = cKDTree(pos)
    near = tree.query(pos, k=2)[0][:, 1]
    rad = np.clip(np.minimum(target, 0.5 * near), rmin * 0.5, rmax)
    pairs = tree.query_pairs(2 * rmax, output_type="ndarray")
    gap = np.hypot(*(pos[pairs[:, 1]] - pos[pairs[:, 0]]).T) - rad[pairs[:, 0]] - rad[pairs[:, 1]]
    pairs = pairs[gap <= 0.45 * rmin]  # bonds across small gaps (g_inst > 0) for ~41k bonds
    return pos, rad, pairs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=20000)
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args(argv)
    pos, rad, pairs = packing(args.particles)
    model = bonded_pairs(pos, rad, pairs[:, 0], pairs[:, 1], ten=39.1e6, coh=39.1e6)
    y = pos[:, 1]
    fixed = (y < y.min() + 1e-4) | (y > y.max() - 1e-4)
    print(f"particles {model.n_particles}, bonds {model.n_contacts}, "
          f"radii {rad.min() * 1e3:.3f}-{rad.max() * 1e3:.3f} mm")
    results = {}
    for threads in (1, 2):
        if threads > numba.config.NUMBA_NUM_THREADS:
            continue
        numba.set_num_threads(threads)
        t0 = time.perf_counter()
        sim = Simulation(model, damping=0.7, dt_safety=0.4, fixed=fixed,
                         parallel=threads > 1)
        sim.set_particle_velocity(np.flatnonzero(y > y.max() - 1e-4), (0.0, -0.05))
        sim.run(10)
        first = time.perf_counter() - t0
        sim.run(200)  # settle into the steady loading phase
        t0 = time.perf_counter()
        sim.run(args.steps)
        wall = time.perf_counter() - t0
        rate = args.steps * model.n_particles / wall
        results[threads] = rate
        print(f"threads {threads}: {rate / 1e6:.2f} M particle-steps/s "
              f"({args.steps / wall:.0f} steps/s, {wall:.2f} s), set-up + first call "
              f"{first:.2f} s (compile or cache load), dt {sim.dt:.3g} s, rebuilds "
              f"{sim.rebuilds}, broken {sim.broken_count()}, contacts {sim.ci.size}")
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory {peak_mb:.0f} MB")
    return results


if __name__ == "__main__":
    main()
