"""Exact occupancy time on open grids, beside a plain dense solve in the same run, and data-collection throughput.

    python benchmarks/occupancy.py            # sizes 10, 20, 30, 50 (100 ... 2500 states)
    python benchmarks/occupancy.py --sizes 10 20 --threads 2

The plain baseline solves ``(I - gamma P_pi)^T X = P^T`` with all ``S * A`` right-hand sides (``numpy.linalg.solve``),
which is what one writes first. ``gridworlds.exact.discounted_occupancy`` inverts the ``(S, S)`` system once
(``S`` right-hand sides) and multiplies by the sparse ``P``. Both results are compared entry by entry.
"""

from __future__ import annotations

import argparse
import os
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 30, 50], help="side of the open grid")
    parser.add_argument("--gamma", type=float, default=0.9)
    parser.add_argument("--threads", type=int, default=1, help="BLAS threads (set before numpy loads)")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many runs")
    args = parser.parse_args()
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.threads)

    import numpy as np

    import gridworlds
    from gridworlds import exact

    def best_time(fn):
        times, result = [], None
        for _ in range(args.repeats):
            start = time.perf_counter()
            result = fn()
            times.append(time.perf_counter() - start)
        return min(times), result

    print(f"gamma = {args.gamma}, BLAS threads = {args.threads}, best of {args.repeats}")
    print(f"{'states':>7} {'exact (s)':>10} {'plain solve (s)':>16} {'ratio':>6} {'max |diff|':>11}")
    for size in args.sizes:
        env = gridworlds.make("open", size=size, slip=0.1)
        S, A = env.n_states, env.n_actions
        P, pi = env.P, gridworlds.uniform_policy(S, A)

        def plain(P=P, pi=pi, S=S, A=A):
            P_pi = np.einsum("sa,sax->sx", pi, P)
            X = np.linalg.solve((np.eye(S) - args.gamma * P_pi).T, P.reshape(S * A, S).T)
            return (1 - args.gamma) * X.T.reshape(S, A, S)

        t_fast, M = best_time(lambda P=P, pi=pi: exact.discounted_occupancy(P, pi, args.gamma))
        t_plain, M_plain = best_time(plain)
        diff = np.abs(M - M_plain).max()
        del M, M_plain
        print(f"{S:>7} {t_fast:>10.3f} {t_plain:>16.3f} {t_fast / t_plain:>6.2f} {diff:>11.1e}")

    env = gridworlds.make("four_rooms", slip=0.1)
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    for n, length in ((1000, 1000), (10000, 100)):
        t, data = best_time(lambda n=n, length=length: gridworlds.collect_trajectories(env, pi, n, length, seed=0))
        print(f"collect_trajectories four_rooms {n} x {length}: {len(data) / t / 1e6:.2f} M transitions/s")


if __name__ == "__main__":
    main()
