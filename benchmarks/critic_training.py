"""How fast does the contrastive critic reach the exact ratio, and how do the metrics move with the data size?

    python benchmarks/critic_training.py                      # both studies, results in benchmarks/results/
    python benchmarks/critic_training.py --study time --parametrisations l2

*time*: for each parametrisation with its default hyperparameters (``scaffolding.config.DEFAULT_CONFIGS``) on 2000
trajectories, training runs of doubling length (125, 250, ... steps up to ``--max-steps``); each run starts from
scratch with the learning-rate schedule spread over its own length. Reported: the wall time of the shortest run whose
weighted Pearson reaches ``--target`` (0.95), with that run's excess loss and reach rate.

*data*: crl-compare's training run (the ``compare`` preset, ``scaffolding.config.COMPARE``: l2, batch 1024, 2000 steps)
on datasets of increasing size (trajectories of length 100); a plot of Pearson, excess loss and reach rate against the
number of transitions.

Every run is one ``TrainingConfig`` and one ``CompareSettings``, scored by ``crl_compare.cli.run`` against
``gridworlds.exact``. One process, one torch thread (``--n-threads``): run nothing else heavy at the same time,
timings are wall-clock.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from crl_compare.cli import CompareSettings, run
from scaffolding.config import COMPARE, resolve_config


def time_to_target(parametrisations, target, max_steps, threads, n_trajectories, max_excess=0.05):
    """Doubling runs until Pearson >= target *and* excess loss <= max_excess (Pearson alone ignores offset and
    scale: an l2 critic whose bias has not caught up correlates well but is a poor classifier)."""
    rows = []
    for parametrisation in parametrisations:
        steps, first_pearson, first_both = 125, None, None
        while steps <= max_steps and first_both is None:
            # The implementation's own hyperparameters for this parametrisation; only the length varies.
            config = resolve_config(parametrisation, n_steps=steps, n_threads=threads)
            metrics = run(CompareSettings(n_trajectories=n_trajectories, quiet=True), config)["metrics"]
            keys = ("pearson", "excess_loss", "reach_rate_learned", "train_seconds")
            row = {"parametrisation": parametrisation, "steps": steps, **{k: metrics[k] for k in keys}}
            print(
                f"  {parametrisation:>13} {steps:>6} steps {row['train_seconds']:7.1f} s  "
                f"Pearson {row['pearson']:.4f}  excess {100 * row['excess_loss']:5.2f}%  "
                f"reach {100 * row['reach_rate_learned']:5.1f}%",
                flush=True,
            )
            rows.append(row)
            if first_pearson is None and metrics["pearson"] >= target:
                first_pearson = row
            if metrics["pearson"] >= target and metrics["excess_loss"] <= max_excess:
                first_both = row
            steps *= 2
        summary = {
            "parametrisation": parametrisation,
            "seconds_to_pearson": None if first_pearson is None else first_pearson["train_seconds"],
            "seconds_to_pearson_and_excess": None if first_both is None else first_both["train_seconds"],
        }
        print(
            f"  {parametrisation:>13}: Pearson >= {target} after {summary['seconds_to_pearson']} s; "
            f"also excess <= {100 * max_excess:.0f}% after {summary['seconds_to_pearson_and_excess']} s",
            flush=True,
        )
        rows.append(summary)
    return rows


def data_sweep(sizes, parametrisation, threads):
    rows = []
    for n in sizes:
        config = dataclasses.replace(COMPARE, parametrisation=parametrisation, n_threads=threads)
        metrics = run(CompareSettings(n_trajectories=n, quiet=True), config)["metrics"]
        keys = ("pearson", "spearman", "excess_loss", "reach_rate_learned", "reach_rate_exact_ratio")
        rows.append({"transitions": n * 100, **{k: metrics[k] for k in keys}})
        print(
            f"  {n * 100:>8} transitions  Pearson {metrics['pearson']:.4f}  "
            f"excess {100 * metrics['excess_loss']:5.2f}%  reach {100 * metrics['reach_rate_learned']:5.1f}%",
            flush=True,
        )
    return rows


def plot_sweep(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [r["transitions"] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4), constrained_layout=True)
    for ax, key, label in zip(
        axes,
        ("pearson", "excess_loss", "reach_rate_learned"),
        ("weighted Pearson of $f$ vs $\\log R$", "excess loss over Bayes-optimal", "goal reached in 100 steps"),
        strict=True,
    ):
        ax.plot(x, [r[key] for r in rows], "o-")
        ax.set_xscale("log")
        ax.set_xlabel("transitions in the dataset")
        ax.set_title(label)
    axes[0].axhline(0.95, color="k", linestyle="--", linewidth=1)
    axes[1].axhline(0.05, color="k", linestyle="--", linewidth=1)
    target = [0.9 * r["reach_rate_exact_ratio"] for r in rows]
    axes[2].plot(x, target, "k--", linewidth=1, label="90% of exact-R greedy")
    axes[2].legend()
    fig.savefig(path, dpi=110)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--study", choices=["time", "data", "both"], default="both")
    p.add_argument("--parametrisations", nargs="+", default=["mlp", "inner_product", "l2"])
    p.add_argument("--target", type=float, default=0.95)
    p.add_argument("--max-steps", type=int, default=8000)
    p.add_argument("--n-trajectories", type=int, default=2000, help="data for the time study")
    p.add_argument("--sizes", type=int, nargs="+", default=[1000, 3000, 10000, 30000], help="numbers of trajectories")
    p.add_argument("--sweep-parametrisation", default="l2")
    p.add_argument("--n-threads", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    results = {}
    if args.study in ("time", "both"):
        print(
            f"time to weighted Pearson >= {args.target} (four_rooms, gamma 0.9, {args.n_trajectories} x 100 "
            "transitions, each parametrisation's default hyperparameters)"
        )
        results["time"] = time_to_target(
            args.parametrisations, args.target, args.max_steps, args.n_threads, args.n_trajectories
        )
    if args.study in ("data", "both"):
        print(f"metrics against dataset size ({args.sweep_parametrisation}, crl-compare's training run)")
        results["data"] = data_sweep(args.sizes, args.sweep_parametrisation, args.n_threads)
        plot_sweep(results["data"], args.out / "metrics_vs_data.png")
    path = args.out / "critic_training.json"
    previous = json.loads(path.read_text()) if path.exists() else {}  # one study keeps the other's last results
    path.write_text(json.dumps({**previous, **results}, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
