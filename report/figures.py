"""The figures of the written report (``REPORT.md``), made with *your* implementation.

    python report/figures.py --impl assignment --runs compare-quick compare --out report/figures

- ``plain_mean_shift.png``: your ``Critic`` trained at several batch sizes ``B`` twice, with your binary NCE (through
  your ``contrastive_step_loss``) and with the plain mean of the per-logit losses over all ``B^2`` logits (given
  below, ``plain_mean_step_loss``); for each run the mean of ``f - log R`` over the data's ``(s, a)`` and the
  futures' ``M[s, a]``.
- ``infonce_offset.png``: your ``Critic`` trained with your InfoNCE without the logsumexp penalty; the goal-reaching
  rate of the greedy policy on the learned table, on the table minus your ``infonce_offset``, and on the exact
  ``log R``, with the fraction of ``(s, g)`` whose greedy action differs from the exact ratio's.
- ``pearson_vs_excess.png``: the weighted Pearson correlation against the excess loss of your ``crl-compare`` runs
  (``--runs``: their ``--out`` folders, e.g. a quick and a default run).

Every number of the figures is also written to ``OUT/report_numbers.json``. The training runs are small (the
``fast`` preset on ``four_rooms`` with 3000 trajectories): a few minutes in all on one core.
"""

from __future__ import annotations

import argparse
import json
import types
from pathlib import Path
from typing import Any

import numpy as np

BATCH_SIZES = (8, 32, 128)
LAYOUT, N_TRAJECTORIES, LENGTH, SEED = "four_rooms", 3000, 100, 0
HORIZON = 100


def plain_mean_step_loss(critic: Any, states: Any, actions: Any, futures: Any, loss: str, config: Any) -> tuple:
    """The plain mean over all ``B^2`` logits of ``-log sigmoid(f)`` (the ``B`` positives on the diagonal) and
    ``-log sigmoid(-f)`` (the ``B(B - 1)`` negatives): the classes are weighted by how often they occur, not equally.
    Given code, for the figure only."""
    import torch

    logits = critic.pairwise(states, actions, futures)
    labels = torch.eye(logits.shape[0], dtype=logits.dtype)
    per_logit = torch.nn.functional.binary_cross_entropy_with_logits(logits, labels, reduction="none")
    return per_logit.mean(), logits


def _setup() -> tuple[Any, np.ndarray, Any, Any]:
    import gridworlds
    from gridworlds import exact

    env = gridworlds.make(LAYOUT)
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    dataset = gridworlds.collect_trajectories(env, pi, N_TRAJECTORIES, LENGTH, SEED)
    truth = exact.ExactTruth(env.P, pi, 0.9, gridworlds.empirical_sa_distribution(dataset))
    return env, pi, dataset, truth


def _train(impl: str, dataset: Any, module: Any = None, **overrides: Any) -> np.ndarray:
    from crl_compare.impl import load_module
    from scaffolding import training
    from scaffolding.config import resolve_config

    critic_module = module or load_module(impl, "critic")
    sampler = load_module(impl, "sampling").sample_positive_pairs
    config = resolve_config("mlp", "fast", seed=SEED, **overrides)
    critic, _ = training.train_critic(dataset, config, module=critic_module, sampler=sampler, progress=False)
    return np.asarray(critic.logit_table(), dtype=np.float64)


def _mean_shift(logits: np.ndarray, truth: Any) -> float:
    """``sum w (f - log R)`` over the triples with ``M > 0``, ``w = p_sa M`` normalised."""
    weights = truth.p_sa[:, :, None] * truth.M
    keep = weights > 0
    return float(np.sum(weights[keep] * (logits - truth.log_R)[keep]) / np.sum(weights[keep]))


def plain_mean_shift(impl: str, out: Path, numbers: dict) -> None:
    import matplotlib.pyplot as plt

    from crl_compare.impl import load_module

    _, _, dataset, truth = _setup()
    student = load_module(impl, "critic")
    plain = types.SimpleNamespace(Critic=student.Critic, contrastive_step_loss=plain_mean_step_loss)
    rows = []
    for B in BATCH_SIZES:
        nce = _mean_shift(_train(impl, dataset, batch_size=B, loss="binary_nce"), truth)
        mean = _mean_shift(_train(impl, dataset, module=plain, batch_size=B, loss="binary_nce"), truth)
        rows.append({"B": B, "binary_nce": nce, "plain_mean": mean})
    numbers["plain_mean_shift"] = rows
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(BATCH_SIZES, [r["binary_nce"] for r in rows], "o-", label="your binary NCE (classes weighted equally)")
    ax.plot(BATCH_SIZES, [r["plain_mean"] for r in rows], "s-", label="plain mean over all B^2 logits")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("batch size B")
    ax.set_ylabel("mean of f - log R (nats)")
    ax.axhline(0.0, color="grey", lw=0.5)
    ax.legend(fontsize=8)
    ax.set_title("Where the plain mean's optimum sits")
    fig.tight_layout()
    fig.savefig(out / "plain_mean_shift.png", dpi=120)
    plt.close(fig)


def infonce_offset(impl: str, out: Path, numbers: dict) -> None:
    import matplotlib.pyplot as plt

    from crl_compare.impl import load_module
    from gridworlds import exact

    _, _, dataset, truth = _setup()
    logits = _train(impl, dataset, loss="infonce", logsumexp_penalty=0.0)
    offset = np.asarray(load_module(impl, "critic").infonce_offset(logits, truth.m), dtype=np.float64)
    corrected = logits - offset[:, :, None]
    exact_actions = exact.greedy_actions(truth.log_R)
    tables = {"learned f": logits, "f - your offset": corrected, "exact log R": truth.log_R}
    rows = {}
    for name, table in tables.items():
        actions = exact.greedy_actions(table)
        rows[name] = {
            "reach_rate": truth.reach_rate(actions, HORIZON),
            "differs_from_exact_greedy": float(np.mean(actions != exact_actions)),
        }
    rows["offset"] = {"min": float(offset.min()), "max": float(offset.max()), "std": float(offset.std())}
    numbers["infonce_offset"] = rows
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.5))
    names = list(tables)
    axes[0].bar(names, [rows[n]["reach_rate"] for n in names], color=["tab:red", "tab:blue", "tab:grey"])
    axes[0].set_ylabel(f"greedy reach rate within {HORIZON} steps")
    axes[0].set_ylim(0, 1.05)
    axes[1].hist(offset.ravel(), bins=30, color="tab:red")
    axes[1].set_xlabel("your infonce_offset c(s, a) of the learned table")
    axes[1].set_ylabel("(s, a) pairs")
    fig.suptitle("InfoNCE without the penalty: greedy actions before and after removing the offset", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "infonce_offset.png", dpi=120)
    plt.close(fig)


def pearson_vs_excess(runs: list[Path], out: Path, numbers: dict) -> None:
    import matplotlib.pyplot as plt

    rows = []
    for run in runs:
        metrics = json.loads((run / "metrics.json").read_text())
        c = metrics["config"]
        label = f"{run.name}: {c['n_trajectories']} x {c['length']} transitions, {c['n_steps']} steps"
        rows.append({"run": label, "pearson": metrics["pearson"], "excess_loss": metrics["excess_loss"]})
    numbers["pearson_vs_excess"] = rows
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for row in rows:
        ax.scatter(row["excess_loss"], row["pearson"], s=40)
        ax.annotate(row["run"], (row["excess_loss"], row["pearson"]), fontsize=7, xytext=(4, 4),
                    textcoords="offset points")  # fmt: skip
    ax.set_xlabel("excess loss over the Bayes-optimal loss (relative)")
    ax.set_ylabel("weighted Pearson with log R")
    ax.set_title("Two measures of the same critic")
    fig.tight_layout()
    fig.savefig(out / "pearson_vs_excess.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--impl", default="assignment", help="your implementation (default: %(default)s)")
    parser.add_argument("--runs", type=Path, nargs="*", default=[], help="crl-compare --out folders (figure 3)")
    parser.add_argument("--out", type=Path, default=Path("report/figures"))
    parser.add_argument("--only", choices=("plain_mean_shift", "infonce_offset", "pearson_vs_excess"), default=None)
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    args.out.mkdir(parents=True, exist_ok=True)
    numbers: dict = {"impl": args.impl}
    if args.only in (None, "plain_mean_shift"):
        plain_mean_shift(args.impl, args.out, numbers)
    if args.only in (None, "infonce_offset"):
        infonce_offset(args.impl, args.out, numbers)
    if args.only in (None, "pearson_vs_excess") and args.runs:
        pearson_vs_excess(args.runs, args.out, numbers)
    (args.out / "report_numbers.json").write_text(json.dumps(numbers, indent=2) + "\n")
    print(json.dumps(numbers, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
