#!/usr/bin/env python3
"""The Hungarian solver against scipy.optimize.linear_sum_assignment on the same matrices.

Usage: scripts/bench_hungarian.py PYTHON_WITH_SCIPY RUST_EXAMPLE_BIN [N ...]
Rebuilds the seeded uniform matrices of agent/brain/examples/assign_bench.rs in numpy (splitmix64
from the seed 0x5EED ^ n, row-major), solves each with scipy (best of 3) and with the project's
solver (the example binary, best of 3), and prints one row per size: both times, the ratio and
whether the two optimal costs agree (to 1e-9 relative). Exits 1 when a cost differs.
"""
import json
import subprocess
import sys
import time


def matrix(np, n):
    golden = np.uint64(0x9E3779B97F4A7C15)
    k = np.arange(1, n * n + 1, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = np.uint64(0x5EED ^ n) + k * golden
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return ((z >> np.uint64(11)).astype(np.float64) / float(1 << 53)).reshape(n, n)


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    import numpy as np
    from scipy.optimize import linear_sum_assignment

    example, sizes = sys.argv[2], [int(a) for a in sys.argv[3:]] or [10, 100, 500, 1000, 2000, 5000]
    out = subprocess.run([example, "--reps", "3", *map(str, sizes)], check=True, capture_output=True, text=True)
    ours = {r["n"]: r for r in map(json.loads, out.stdout.split())}
    print(f"{'n':>6} {'ours s':>10} {'scipy s':>10} {'ours/scipy':>11} {'costs':>6}")
    bad = 0
    for n in sizes:
        c = matrix(np, n)
        best = float("inf")
        for _ in range(3):
            t = time.perf_counter()
            r, col = linear_sum_assignment(c)
            best = min(best, time.perf_counter() - t)
        cost = float(c[r, col].sum())
        same = abs(cost - ours[n]["cost"]) <= 1e-9 * max(1.0, cost)
        bad += not same
        print(f"{n:>6} {ours[n]['best_s']:>10.6f} {best:>10.6f} {ours[n]['best_s'] / best:>11.2f} "
              f"{'equal' if same else 'DIFFER'}")
        if not same:
            print(f"       ours {ours[n]['cost']!r}, scipy {cost!r}")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
