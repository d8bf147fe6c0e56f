"""The course's claims that need a fully trained critic, checked: exits 1 (and says which) when one fails.

    python benchmarks/claims.py              # about 25 s on one quiet core; writes benchmarks/results/claims.json

*Representation greedy gets around walls* (Q5, lecture Sec. 3.2): an ``l2`` critic trained with its default
preset on four_rooms (2000 uniform trajectories of 100 steps, gamma 0.9, seed 0). Two goal-conditioned policies,
both evaluated exactly (``gridworlds.exact.reach_probability``, horizon 60, every start != goal):

* representation greedy: ``l2.greedy_action_in_representation(phi(s, a), psi(g))``, the action whose
  representation is nearest the goal's;
* coordinate greedy: ``l2.coordinate_greedy_policy``, the neighbouring cell nearest the goal in ``(row, col)``.

Claimed: the representation policy reaches more goals overall and across walls (pairs whose straight segment
crosses a wall cell), and it reaches more than half of the pairs the coordinate policy fails (< 0.5). Measured at
seed 0: 82% against 60% overall, 72% of the coordinate failures rescued.

The faster claims (sampler law, occupancy rate, Eq. 8 and 10, InfoNCE's free constant, policy iteration, Eq. 16)
are tests: ``tests/test_claims/``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def segment_crosses_wall(cells: np.ndarray, walls: np.ndarray, n_points: int = 64) -> np.ndarray:
    """``(S, S)`` bool: the straight segment between two cells' centres passes through a wall cell."""
    t = np.linspace(0.0, 1.0, n_points)[None, None, :, None]
    points = cells[:, None, None, :] * (1 - t) + cells[None, :, None, :] * t  # (S, S, n, 2)
    rows, cols = np.rint(points[..., 0]).astype(int), np.rint(points[..., 1]).astype(int)
    return walls[rows, cols].any(axis=2)


def representation_against_coordinates(seed: int, horizon: int) -> dict[str, float]:
    """Train the l2 critic and return the reach rates of both greedy policies (see the module docstring)."""
    import torch

    import gridworlds
    from gridworlds import exact as truth
    from solutions.critic import train_critic
    from solutions.l2 import coordinate_greedy_policy, greedy_action_in_representation

    torch.set_num_threads(1)
    env = gridworlds.make("four_rooms")
    S, A = env.n_states, env.n_actions
    data = gridworlds.collect_trajectories(env, gridworlds.uniform_policy(S, A), 2000, 100, seed)
    critic, _ = train_critic(data, gamma=0.9, parametrisation="l2", seed=seed, progress=False)
    with torch.no_grad():
        phi = critic.phi(torch.arange(S).repeat_interleave(A), torch.arange(A).repeat(S)).double().numpy()
        psi = critic.psi(torch.arange(S)).double().numpy()
    rep_actions = greedy_action_in_representation(phi.reshape(S, A, -1), psi)
    coord_actions = coordinate_greedy_policy(env.P, env.cells)
    rep = truth.reach_probability(env.P, rep_actions, horizon)
    coord = truth.reach_probability(env.P, coord_actions, horizon)
    off = ~np.eye(S, dtype=bool)
    blocked = segment_crosses_wall(env.cells, env.walls) & off
    fails = off & (coord < 0.5)
    return {
        "representation_success": truth.reach_rate(env.P, rep_actions, horizon),
        "coordinate_success": truth.reach_rate(env.P, coord_actions, horizon),
        "other_room_representation": float(rep[blocked].mean()),
        "other_room_coordinate": float(coord[blocked].mean()),
        "rescued": float(np.mean(rep[fails] > 0.5)),
    }


def failed_claims(r: dict[str, float]) -> list[str]:
    """The claims the numbers contradict (empty when all hold)."""
    checks = {
        "representation greedy reaches more goals than coordinate greedy": r["representation_success"]
        > r["coordinate_success"],
        "... and more goals across walls": r["other_room_representation"] > r["other_room_coordinate"],
        "... and rescues more than half of the coordinate policy's failures": r["rescued"] > 0.5,
    }
    return [claim for claim, holds in checks.items() if not holds]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--horizon", type=int, default=60)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    args = parser.parse_args(argv)
    result = representation_against_coordinates(args.seed, args.horizon)
    for key, value in result.items():
        print(f"  {key:>26}  {100 * value:5.1f}%")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "claims.json").write_text(json.dumps({"seed": args.seed, **result}, indent=2) + "\n")
    failed = failed_claims(result)
    for claim in failed:
        print(f"claim failed: {claim}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
