r"""``crl-compare``: train a contrastive critic on a gridworld and compare it with the exact occupancy ratio.

Read top to bottom. Three dataclasses hold every setting, each with one name and one default:
``scaffolding.config.TrainingConfig`` (how the Monte Carlo critic is trained; crl-compare's defaults are the
``compare`` preset, ``scaffolding.config.COMPARE``), ``scaffolding.config.TDConfig`` (how the TD critic of
``--method td`` is trained; defaults: the ``td`` preset) and ``CompareSettings`` (everything else: the map, the data,
the implementation, the outputs). The command line is derived from their fields (``n_steps`` -> ``--n-steps``), so a
new or renamed field needs no edit here; a field both configs have (``--n-steps``, ``--batch-size``, ``--lr``,
``--seed``) sets the one of the chosen ``--method``. ``run`` collects data with the uniform policy, trains the critic
of the chosen implementation (``--impl``), scores it against ``gridworlds.exact``, and with ``--out DIR`` writes
``metrics.json``, ``tables.npz`` and ``comparison.png`` (plus ``explorer.html`` with ``--html``).

What is compared (weights ``w[s, a, g] = p_sa[s, a] m[g]``, the distribution of the negatives):

* weighted Pearson and Spearman between the learned logits ``f(s, a, g)`` and ``log R(s, a, g)``;
* the excess loss ``loss(f) / loss(log R) - 1`` of the exact expected classifier loss (minus lecture Eq. 9);
* goal-reaching: the probability of arriving at ``g`` within ``horizon`` steps, averaged over all start-goal pairs,
  for the greedy policy ``argmax_a f``, the greedy policy on the exact ratio, and the optimal policy (greedy ties:
  ``gridworlds.exact``'s one rule).

``p_sa`` is the empirical state-action distribution of the dataset (the positives' ``(s, a)``) and ``M`` the exact
occupancy of the data policy, so ``log R`` is what a perfect classifier on infinitely many pairs from this data's
``(s, a)`` would learn.

``--observation coords|pixels|random_features`` trains ``scaffolding.observation_critic.ObservationCritic`` on
observations emitted from the states (defaults: ``scaffolding.config.OBSERVATION_CONFIGS[kind]``), and
``--held-out-goals K`` keeps ``K`` goals out of every training pair; the metrics then come on all, seen and held-out
goals against ``gridworlds.exact.held_out_log_ratio`` (``crl_compare.observation``). The default, ``onehot`` with no
held-out goal, is the run above, unchanged.

``--goals K`` compares on ``K`` goals sampled from the seed, the ``(S, A, K)`` goal columns of both sides, from sparse
solves and without any ``(S, A, S)`` table (``crl_compare.large_map``, which says exactly what is computed); a map
above the env's dense limit (``large_maze``, 10^4 states) always runs this way, with 100 goals unless ``--goals`` says
otherwise (give ``--horizon 1000`` there: its longest shortest paths are about 640 moves).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import sys
import time
import typing
from pathlib import Path
from typing import Any

import numpy as np

import gridworlds
from gridworlds import exact
from scaffolding import training
from scaffolding.config import (
    COMPARE,
    OBSERVATION_CONFIGS,
    OBSERVATION_CRITIC_OPTIONS,
    OBSERVATION_TABLE_SAMPLES,
    TD,
    TDConfig,
    TrainingConfig,
    config_fields,
)
from scaffolding.observation_critic import observation_module

from . import large_map, observation, td
from .explorer import write_explorer
from .figures import comparison_figure, td_figure
from .impl import load_module
from .scoring import score


def _default_impl() -> str:
    """``solutions`` (the reference) where course staff have it installed, ``assignment`` in the student release."""
    return "solutions" if importlib.util.find_spec("solutions") is not None else "assignment"


def _setting(default: Any, help: str) -> Any:
    return dataclasses.field(default=default, metadata={"help": help})


@dataclasses.dataclass(frozen=True)
class CompareSettings:
    """The settings of a comparison that are not training hyperparameters (those are ``TrainingConfig``'s; its
    ``gamma`` and ``seed`` also set the exact side and the data)."""

    layout: str = _setting("four_rooms", "map: open, four_rooms, maze or large_maze (10^4 states: sampled goals)")
    slip: float = _setting(0.0, "probability that a move goes astray")
    n_trajectories: int = _setting(30_000, "dataset: number of trajectories of the uniform policy")
    length: int = _setting(100, "dataset: transitions per trajectory")
    horizon: int = _setting(100, "steps allowed to reach a goal")
    impl: str = _setting(
        _default_impl(), "implementation: a package (solutions, assignment) or a directory of a student's files"
    )
    state: int | None = _setting(None, "state s shown in the figure (None: 0, the top-left cell)")
    action: int = _setting(gridworlds.STAY, "action a shown in the figure (4: stay)")
    goal: int | None = _setting(None, "goal g of the figure's policy panel (None: S - 1, the bottom-right cell)")
    method: str = _setting("mc", "mc: the Monte Carlo contrastive critic (Q3); td: the temporal-difference critic (Q7)")
    target: str = _setting("greedy", "td only: the target policy (greedy, data, uniform, a direction, or a .npy table)")
    observation: str = _setting("onehot", "what the critic sees: onehot, coords, pixels or random_features")
    observation_noise: float = _setting(0.0, "std of the Gaussian noise of coords or random_features observations")
    held_out_goals: int = _setting(0, "K goals (chosen from the seed) that are never a future in the training pairs")
    goals: int = _setting(
        0, "compare on K goals sampled from the seed (crl_compare.large_map); 0: all, or 100 above the dense limit"
    )
    quiet: bool = _setting(False, "no progress bar")
    out: Path | None = _setting(None, "write metrics.json, tables.npz, comparison.png here")
    html: bool = _setting(False, "also write OUT/explorer.html, the interactive explorer (needs --out)")


# -- the run ----------------------------------------------------------------------------------------------------------
def collect(settings: CompareSettings, config: TrainingConfig) -> tuple[Any, np.ndarray, Any]:
    """``(env, pi, dataset)``: the map and ``n_trajectories`` of the uniform policy, seeded by ``config.seed``."""
    env = gridworlds.make(settings.layout, slip=settings.slip)
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    dataset = gridworlds.collect_trajectories(env, pi, settings.n_trajectories, settings.length, config.seed)
    return env, pi, dataset


def train(
    settings: CompareSettings,
    config: TrainingConfig,
    dataset: Any,
    env: Any = None,
    held_out: np.ndarray | None = None,
    goals: np.ndarray | None = None,
) -> tuple[np.ndarray, dict, float]:
    """Train the implementation's critic (``scaffolding.training.train_critic`` with its ``critic`` module and its
    ``sampling.sample_positive_pairs``, so its ``Critic``, loss and sampler are what runs); return
    ``(logits (S, A, S), log, seconds)``.

    With ``settings.observation`` other than ``onehot`` the critic is an ``ObservationCritic`` on that observation
    of ``env`` (its loss still the implementation's); with ``held_out`` goals the sampler is the implementation's
    ``generalisation.sample_pairs_avoiding`` (Q8)."""
    critic_module = load_module(settings.impl, "critic")
    if held_out is not None and len(held_out):
        sampler = observation.held_out_sampler(settings.impl, held_out)
    else:
        sampler = load_module(settings.impl, "sampling").sample_positive_pairs
    if settings.observation != "onehot":
        observer = observation.observer_for(env, settings.observation, settings.observation_noise)
        options = OBSERVATION_CRITIC_OPTIONS.get(settings.observation, {})
        critic_module = observation_module(
            critic_module, observer, config.seed, n_table_samples=OBSERVATION_TABLE_SAMPLES, **options
        )
    start = time.perf_counter()
    critic, log = training.train_critic(
        dataset, config, module=critic_module, sampler=sampler, progress=not settings.quiet
    )
    seconds = time.perf_counter() - start
    S, A = dataset.n_states, dataset.n_actions
    if goals is not None:  # sampled goals (crl_compare.large_map): their columns (S, A, K), no (S, A, S) table
        return large_map.goal_logits(critic, goals), log, seconds
    logits = np.asarray(critic.logit_table(), dtype=np.float64)
    if logits.shape != (S, A, S) or not np.isfinite(logits).all():
        raise ValueError(f"critic.logit_table() must be a finite (S, A, S) = {(S, A, S)} table, got {logits.shape}")
    return logits, log, seconds


def default_config(settings: CompareSettings) -> TrainingConfig:
    """The training preset of a comparison: ``COMPARE`` on one-hot states, ``OBSERVATION_CONFIGS[kind]`` else."""
    if settings.observation == "onehot":
        return COMPARE
    if settings.observation not in OBSERVATION_CONFIGS:
        raise ValueError(f"observation must be one of {observation.OBSERVATIONS}, got {settings.observation!r}")
    return OBSERVATION_CONFIGS[settings.observation]


def run(settings: CompareSettings, config: TrainingConfig | None = None, td_config: TDConfig = TD) -> dict[str, Any]:
    """Train, compare, and return ``{"metrics": ..., "tables": ..., "log": ..., "env": ...}`` (``config``: the
    training settings, by default ``default_config(settings)``; ``td_config``: the TD critic's settings, used with
    ``settings.method == "td"``; its seed is ``config.seed``, which also seeds the data)."""
    t_start = time.perf_counter()
    config = default_config(settings) if config is None else config
    # A missing or broken implementation is reported now, not after the data collection (seconds on the default map).
    load_module(settings.impl, "td" if settings.method == "td" else "critic")
    env, pi, dataset = collect(settings, config)
    if large_map.samples_goals(env, settings.goals):  # --goals K, or a map above the dense limit
        return large_map.run(settings, config, env, pi, dataset, t_start, train, run_config)
    if settings.method == "td":
        if settings.observation != "onehot" or settings.held_out_goals:
            raise ValueError("--observation and --held-out-goals apply to --method mc only")
        return run_td(settings, config, dataclasses.replace(td_config, seed=config.seed), env, pi, dataset, t_start)
    if settings.observation not in observation.OBSERVATIONS:
        raise ValueError(f"observation must be one of {observation.OBSERVATIONS}, got {settings.observation!r}")
    held_out = observation.choose_held_out(env.n_states, settings.held_out_goals, config.seed)
    logits, log, train_seconds = train(settings, config, dataset, env, held_out)
    truth = exact.ExactTruth(env.P, pi, config.gamma, gridworlds.empirical_sa_distribution(dataset))
    if held_out.size:
        goals = observation.goal_metrics(truth, logits, held_out, settings.horizon, score)
        headline = {key: value for key, value in goals["all"].items() if key != "n_goals"}
        headline.update(seen=goals["seen"], held_out=goals["held_out"])
        reference = exact.held_out_log_ratio(truth.M, truth.p_sa, held_out)
    else:
        headline, reference = score(truth, logits, settings.horizon), truth.log_R
    metrics = {
        **headline,
        "train_seconds": train_seconds,
        "total_seconds": time.perf_counter() - t_start,
        "n_states": env.n_states,
        "n_actions": env.n_actions,
        "config": run_config(settings, config),
    }
    tables = {
        "logits": logits,
        "log_ratio": reference,  # log R; with held-out goals gridworlds.exact.held_out_log_ratio(M, p_sa, them)
        "M": truth.M,
        "P": env.P,
        "pi": pi,
        "gamma": np.float64(config.gamma),
        "p_sa": truth.p_sa,
        "optimal_policy": truth.optimal_actions,
        "cells": env.cells,  # (S, 2) row, col of each state
        "walls": env.walls,  # (H, W) bool map: with cells, enough to draw the map
        "loss_curve": np.asarray(log["loss"], dtype=np.float64),
        "observation": np.str_(settings.observation),
        "held_out_goals": held_out,
    }
    return {"metrics": metrics, "tables": tables, "log": log, "env": env}


def run_td(
    settings: CompareSettings,
    config: TrainingConfig,
    td_config: TDConfig,
    env: Any,
    pi: np.ndarray,
    dataset: Any,
    t_start: float,
) -> dict[str, Any]:
    """``--method td``: the implementation's Q7 critic (``crl_compare.td.compare_td``) on the same data, trained
    with ``td_config``; ``config`` gives only ``gamma`` (and, through the caller, the seed)."""
    target = td.parse_target(settings.target, env.n_states, env.n_actions)
    result = td.compare_td(
        dataset,
        env.P,
        config.gamma,
        pi,
        target=target,
        target_name=settings.target,
        td_module=load_module(settings.impl, "td"),
        config=td_config,
        horizon=settings.horizon,
    )
    result["metrics"].update(
        total_seconds=time.perf_counter() - t_start,
        n_states=env.n_states,
        n_actions=env.n_actions,
        config=run_config(settings, config, td_config),
    )
    result["tables"].update(cells=env.cells, walls=env.walls, pi=pi)
    result["env"] = env
    return result


def format_td_table(metrics: dict[str, Any]) -> str:
    c = metrics["config"]
    return "\n".join(
        [
            f"{c['impl']} TD critic (target {c['target']}) on {c['layout']}, gamma = {c['gamma']}, "
            f"{c['n_trajectories']} x {c['length']} transitions, seed {c['seed']}",
            f"  weighted Pearson  (learned f vs the target's exact log(M / q))   {metrics['pearson']:.4f}",
            f"  weighted Spearman                                                 {metrics['spearman']:.4f}",
            f"  weighted mean |f - log(M / q)| (nats)                             {metrics['mean_abs_error']:.3f}",
            f"  goal reached within {c['horizon']} steps (all start != goal pairs):",
            f"      greedy on the TD critic     {100 * metrics['reach_rate_learned']:6.2f}%",
            f"      the target policy           {100 * metrics['reach_rate_target']:6.2f}%",
            f"      optimal policy              {100 * metrics['reach_rate_optimal']:6.2f}%",
            f"  seconds: training {metrics['train_seconds']:.1f}, total {metrics['total_seconds']:.1f}",
        ]
    )


def run_config(settings: CompareSettings, config: TrainingConfig, td_config: TDConfig | None = None) -> dict[str, Any]:
    """The dataclasses as one flat JSON-ready dict (the ``config`` of ``metrics.json``). A TD run records
    ``TDConfig``'s fields and, of ``TrainingConfig``, only ``gamma`` (the rest did not run)."""
    if td_config is None:
        values = {**dataclasses.asdict(settings), **dataclasses.asdict(config)}
    else:
        values = {**dataclasses.asdict(settings), "gamma": config.gamma, **dataclasses.asdict(td_config)}
    return {k: str(v) if isinstance(v, Path) else v for k, v in values.items()}


def format_table(metrics: dict[str, Any]) -> str:
    if "n_goals" in metrics:
        return large_map.format_table(metrics)
    if metrics.get("method") == "td":
        return format_td_table(metrics)
    c = metrics["config"]
    rows = [
        f"{c['impl']} critic ({c['parametrisation']}, {c['loss']}) on {c['layout']}, gamma = {c['gamma']}, "
        f"slip = {c['slip']}, {c['n_trajectories']} x {c['length']} transitions, batch {c['batch_size']}, "
        f"seed {c['seed']}",
        f"  weighted Pearson  (learned f vs exact log R)   {metrics['pearson']:.4f}",
        f"  weighted Spearman (learned f vs exact log R)   {metrics['spearman']:.4f}",
        f"  expected loss: learned {metrics['loss_learned']:.5f}, Bayes-optimal {metrics['loss_bayes_optimal']:.5f}, "
        f"excess {100 * metrics['excess_loss']:.2f}%",
        f"  goal reached within {c['horizon']} steps (all start != goal pairs):",
        f"      greedy on learned f   {100 * metrics['reach_rate_learned']:6.2f}%",
        f"      greedy on exact R     {100 * metrics['reach_rate_exact_ratio']:6.2f}%",
        f"      optimal policy        {100 * metrics['reach_rate_optimal']:6.2f}%",
        f"  seconds: training {metrics['train_seconds']:.1f}, total {metrics['total_seconds']:.1f}",
    ]
    if c.get("observation", "onehot") != "onehot" or "held_out" in metrics:
        rows.insert(1, f"  observation {c['observation']}, {c.get('held_out_goals', 0)} held-out goals")
    if "held_out" in metrics:
        rows.insert(2, "  against gridworlds.exact.held_out_log_ratio:   Pearson  excess loss  greedy reach")
        for name in ("seen", "held_out"):
            m = metrics[name]
            label = f"{name.replace('_', '-')} goals ({m['n_goals']})"
            rows.insert(
                3 + (name == "held_out"),
                f"      {label:<40} {m['pearson']:7.4f}  {100 * m['excess_loss']:10.2f}%  "
                f"{100 * m['reach_rate_learned']:11.2f}%",
            )
    return "\n".join(rows)


# -- outputs ----------------------------------------------------------------------------------------------------------
def write_outputs(result: dict[str, Any], settings: CompareSettings) -> list[Path]:
    """``metrics.json``, ``tables.npz`` and ``comparison.png`` in ``settings.out`` (created), and ``explorer.html``
    with ``settings.html``. JSON is written atomically. Returns the paths written."""
    if "goals" in result["tables"]:  # sampled goals: crl_compare.large_map's files
        return large_map.write_outputs(result, settings)

    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "metrics.json.tmp"
    tmp.write_text(json.dumps(result["metrics"], indent=2) + "\n")
    tmp.replace(out / "metrics.json")
    np.savez_compressed(out / "tables.npz", **result["tables"])
    s = settings.state if settings.state is not None else 0  # top-left room
    g = settings.goal if settings.goal is not None else result["env"].n_states - 1  # bottom-right: far away
    if settings.method == "td":
        td_figure(result, out / "comparison.png")
    else:
        comparison_figure(result, state=int(s), action=settings.action, goal=int(g), path=out / "comparison.png")
    written = [out / "metrics.json", out / "tables.npz", out / "comparison.png"]
    if settings.html:
        written.append(_write_explorer(out))
    return written


def _write_explorer(out: Path) -> Path:
    return Path(write_explorer(out / "tables.npz", out / "metrics.json", out / "explorer.html"))


# -- the command line, derived from the dataclasses -------------------------------------------------------------------
#: Options renamed when the command line came to be derived from ``TrainingConfig``: still accepted, not listed.
RENAMED_OPTIONS = {"--steps": "n_steps", "--threads": "n_threads"}
#: The settings both training configs have: on the command line they set the one of the chosen ``--method``.
SHARED_FIELDS = tuple(name for name in config_fields(TDConfig) if name in config_fields(TrainingConfig))


def _option_type(hint: Any) -> tuple[Any, bool]:
    """``(type for argparse, accepts None)`` of a type hint: ``int``, ``float``, ``str``, ``Path`` or ``X | None``."""
    args = typing.get_args(hint)
    optional = type(None) in args
    if optional:
        (hint,) = [a for a in args if a is not type(None)]
    return hint, optional


def _converter(kind: Any, optional: bool, name: str) -> Any:
    def convert(text: str) -> Any:
        if optional and text.lower() == "none":
            return None
        try:
            return kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--{name} expects {kind.__name__}, got {text!r}") from None

    convert.__name__ = kind.__name__  # argparse names the type in its messages
    return convert


def add_dataclass_options(
    parser: argparse.ArgumentParser,
    cls: type,
    defaults: Any,
    title: str,
    skip: tuple[str, ...] = (),
    suppress: bool = False,
) -> None:
    """One ``--field-name`` option per field of the dataclass ``cls`` (except ``skip``), defaulting to ``defaults``'
    value (none at all with ``suppress``: then only the options given appear); the help is the field's
    ``metadata["help"]``. A ``bool`` field is a flag that turns on, or ``--no-...`` off when its default is on."""
    group = parser.add_argument_group(title)
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        if field.name in skip:
            continue
        flag = "--" + field.name.replace("_", "-")
        default, help_text = getattr(defaults, field.name), field.metadata.get("help", "")
        if suppress:
            default = argparse.SUPPRESS
        kind, optional = _option_type(hints[field.name])
        if kind is bool:
            action = argparse.BooleanOptionalAction if getattr(defaults, field.name) else "store_true"
            group.add_argument(flag, dest=field.name, action=action, default=default, help=help_text)
            continue
        convert = _converter(kind, optional, field.name)
        group.add_argument(
            flag, dest=field.name, type=convert, default=default, help=help_text, metavar=field.name.upper()
        )
        for old, new in RENAMED_OPTIONS.items():
            if new == field.name:
                group.add_argument(old, dest=field.name, type=convert, default=default, help=argparse.SUPPRESS)


def _parser(suppress: bool = False) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="crl-compare",
        description="Train a contrastive critic on a gridworld and compare it with the exact occupancy ratio.",
        epilog=(
            "--seed also seeds the dataset. Options accept None where the setting may be None. With --method td, "
            f"{', '.join('--' + f.replace('_', '-') for f in SHARED_FIELDS)} set the TD critic's settings "
            f"(defaults {', '.join(f'{f}={getattr(TD, f)}' for f in SHARED_FIELDS)}). With --observation KIND "
            "other than onehot the training defaults are scaffolding.config.OBSERVATION_CONFIGS[KIND] instead."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    add_dataclass_options(
        parser, TrainingConfig, COMPARE, "training (scaffolding.config.TrainingConfig)", suppress=suppress
    )
    add_dataclass_options(
        parser, TDConfig, TD, "TD training, --method td (scaffolding.config.TDConfig)", SHARED_FIELDS, suppress
    )
    add_dataclass_options(parser, CompareSettings, CompareSettings(), "comparison", suppress=suppress)
    return parser


def parse_args(argv: list[str] | None = None) -> tuple[CompareSettings, TrainingConfig, TDConfig]:
    """``(settings, training config, TD config)`` from a command line (errors exit with argparse's usage message).

    An option that does not apply to the chosen ``--method`` is an error, not silently ignored."""
    parser = _parser()
    args = vars(parser.parse_args(argv))
    given = set(vars(_parser(suppress=True).parse_args(argv)))
    settings = CompareSettings(**{f.name: args[f.name] for f in dataclasses.fields(CompareSettings)})
    if settings.method not in ("mc", "td"):
        parser.error(f"--method must be mc or td, got {settings.method!r}")
    if settings.html and settings.out is None:
        parser.error("--html writes OUT/explorer.html: give --out DIR too")
    mc_only = set(config_fields(TrainingConfig)) - set(SHARED_FIELDS) - {"gamma", "seed"}
    td_only = set(config_fields(TDConfig)) - set(SHARED_FIELDS)
    wrong = sorted(given & (mc_only if settings.method == "td" else td_only))
    if wrong:
        names = ", ".join("--" + name.replace("_", "-") for name in wrong)
        parser.error(f"{names} do(es) not apply to --method {settings.method}")
    if settings.observation not in observation.OBSERVATIONS:
        kinds = ", ".join(observation.OBSERVATIONS)
        parser.error(f"--observation must be one of {kinds}, got {settings.observation!r}")
    if settings.method == "td" and (settings.observation != "onehot" or settings.held_out_goals):
        parser.error("--observation and --held-out-goals apply to --method mc only")
    try:
        mc_values = {name: args[name] for name in config_fields(TrainingConfig)}
        if settings.observation != "onehot":  # the kind's preset, then the options given
            preset = OBSERVATION_CONFIGS[settings.observation]
            mc_values = {name: args[name] if name in given else getattr(preset, name) for name in mc_values}
        if settings.method == "td":  # the shared options were the TD critic's; the seed seeds the data too
            mc_values.update({name: getattr(COMPARE, name) for name in SHARED_FIELDS if name != "seed"})
        config = TrainingConfig(**mc_values)
        td_changes = {name: args[name] for name in config_fields(TDConfig) if name in td_only or name in given}
        td_config = dataclasses.replace(TD, **td_changes)
    except ValueError as err:
        parser.error(str(err))
    return settings, config, td_config


def main(argv: list[str] | None = None) -> int:
    settings, config, td_config = parse_args(argv)
    try:
        result = run(settings, config, td_config)
        print(format_table(result["metrics"]))
        if settings.out is not None:
            print("wrote " + ", ".join(str(p) for p in write_outputs(result, settings)))
    except (ValueError, TypeError, ImportError, NotImplementedError) as err:
        print(f"crl-compare: {type(err).__name__}: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
