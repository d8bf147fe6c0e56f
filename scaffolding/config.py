"""Every training setting in one place: the two hyperparameter dataclasses and the named presets.

* ``TrainingConfig``: the Monte Carlo contrastive critic (Q3; ``scaffolding.training.train_critic``).
* ``TDConfig``: the temporal-difference critic on a free logit table (Q7; ``scaffolding.td.train_td``).

Each field has one name, one default and a one-line ``metadata["help"]``; ``crl-compare`` derives its options from
them (``n_steps`` -> ``--n-steps``). A preset is a named set of changes to the dataclass defaults, and the measured
reason for its values is written once, beside it:

==========  ==========================================================  ============================================
preset      what runs it                                                object
==========  ==========================================================  ============================================
``default`` ``critic.train_critic(dataset)``, per parametrisation       ``resolve_config(p, "default")``
``fast``    quick runs in tests and notes, per parametrisation          ``resolve_config(p, "fast")``
``grader``  the graded Q3 training runs, per parametrisation            ``resolve_config(p, "grader")``
``compare`` ``crl-compare`` (Monte Carlo)                               ``COMPARE``
``td``      ``crl-compare --method td``                                 ``TD`` (``TDConfig()``)
``observ.`` ``crl-compare --observation KIND`` per kind                 ``OBSERVATION_CONFIGS[kind]``
==========  ==========================================================  ============================================

The dataclass defaults of ``TrainingConfig`` are the ``default`` preset of the course's default parametrisation,
``l2`` (``DEFAULT_PARAMETRISATION``): the one whose greedy policy reaches goals (``COMPARE`` below).
"""

from __future__ import annotations

import dataclasses
from typing import Any

#: The critic parametrisations (CONVENTIONS.md, "The three critic parametrisations").
PARAMETRISATIONS = ("mlp", "inner_product", "l2")
#: The contrastive losses: binary NCE (equal class weights) and InfoNCE.
LOSSES = ("binary_nce", "infonce")
#: The parametrisation every entry point uses when none is given.
DEFAULT_PARAMETRISATION = "l2"


def _setting(default: Any, help: str) -> Any:
    return dataclasses.field(default=default, metadata={"help": help})


@dataclasses.dataclass(frozen=True)
class TrainingConfig:
    """Every hyperparameter of critic training, one name and one default each (the ``l2`` default preset).

    The field names are also the keyword arguments of ``critic.train_critic`` and the options of ``crl-compare``.
    """

    parametrisation: str = _setting(DEFAULT_PARAMETRISATION, "critic parametrisation: mlp, inner_product or l2")
    loss: str = _setting("binary_nce", "contrastive loss: binary_nce or infonce")
    gamma: float = _setting(0.9, "discount factor in [0, 1) of the future offsets")
    n_steps: int = _setting(3000, "number of Adam steps")
    batch_size: int = _setting(256, "positive pairs per batch B (the logit matrix is B x B), at least 2")
    lr: float = _setting(3e-3, "initial Adam learning rate")
    final_lr_fraction: float = _setting(0.1, "the learning rate decays linearly to lr * final_lr_fraction")
    repr_dim: int = _setting(128, "dimension d of phi(s, a) and psi(g) (inner_product and l2)")
    hidden: int = _setting(512, "width of the hidden layers")
    n_hidden: int = _setting(1, "number of hidden layers per network (0: embedding tables; mlp needs >= 1)")
    logsumexp_penalty: float = _setting(0.1, "coefficient of InfoNCE's logsumexp penalty (infonce only), >= 0")
    seed: int = _setting(0, "seed of the batches (numpy) and of the initial weights (torch)")
    n_threads: int | None = _setting(1, "torch threads during training (None: leave torch's setting alone)")

    def __post_init__(self) -> None:
        if self.parametrisation not in PARAMETRISATIONS:
            raise ValueError(f"parametrisation must be one of {PARAMETRISATIONS}, got {self.parametrisation!r}")
        if self.loss not in LOSSES:
            raise ValueError(f"loss must be one of {LOSSES}, got {self.loss!r}")
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma}")
        if self.batch_size < 2 or self.n_steps < 1:
            raise ValueError(f"need batch_size >= 2 and n_steps >= 1, got {self.batch_size} and {self.n_steps}")
        if not self.lr > 0 or not 0.0 <= self.final_lr_fraction <= 1.0:
            raise ValueError(f"need lr > 0 and final_lr_fraction in [0, 1], got {self.lr}, {self.final_lr_fraction}")
        if self.logsumexp_penalty < 0:
            raise ValueError(f"logsumexp_penalty must be >= 0, got {self.logsumexp_penalty}")
        if self.n_threads is not None and self.n_threads < 1:
            raise ValueError(f"n_threads must be None or a positive integer, got {self.n_threads}")


@dataclasses.dataclass(frozen=True)
class TDConfig:
    """Hyperparameters of the TD critic on a free ``(S, A, G)`` logit table; the defaults are the ``td`` preset."""

    n_steps: int = _setting(12_000, "number of Adam steps of the TD critic")
    batch_size: int = _setting(1024, "transitions per batch")
    lr: float = _setting(0.01, "Adam learning rate, decayed linearly to 0 over n_steps")
    tau: float = _setting(0.01, "Polyak rate of the target table")
    decay: bool = _setting(True, "decay the learning rate (off: constant rate, the drifting run of the notes, Sec. 7)")
    seed: int = _setting(0, "seed of the batches (numpy) and of torch")
    goals_per_transition: int = _setting(1, "K random goals per transition (the batch repeats each transition K times)")


#: The presets per parametrisation, as changes to the dataclass defaults.
#:
#: ``default``: chosen to meet the Pearson >= 0.95 and excess loss <= 5% targets on four_rooms (gamma = 0.9, uniform
#: data policy, 2000 trajectories of 100 steps) within 30 s on one thread: measured Pearson mlp 0.959, inner_product
#: 0.966, l2 0.975; excess loss 1.9%, 1.5%, 2.3%.
#:
#: ``fast``: a few seconds for tests and figures, rougher logits. Measured on four_rooms (gamma 0.9, 2000 x 100 uniform
#: trajectories, seed 0; benchmarks/main_job.py, results/main_job.json ``fast_preset``, one thread): Pearson mlp
#: 0.900, inner_product 0.926, l2 0.926; excess loss 6.5%, 4.7%, 7.2% (l2 seeds 1, 2: 7.7%, 6.8%), 2.4-3.6 s of
#: training each. ``l2`` takes 500 steps: at 400 its excess loss was 8.3% (seeds 0-2: 8.3%, 8.6%, 8.2%), above the
#: 8% that a quick run may lose.
#:
#: ``grader``: the graded training runs of Q3 on the 3x3 open grid (gamma 0.7), a few seconds each inside a worker;
#: the measured correlations, offsets and excess losses against their pass thresholds are in tests/GRADER_NOTES.md
#: (mlp Pearson 0.959 against >= 0.90, inner_product 0.962, l2 likewise above 0.90).
_PRESET_CHANGES: dict[str, dict[str, dict[str, Any]]] = {
    "default": {
        "mlp": {"batch_size": 64, "repr_dim": 32, "hidden": 256},
        "inner_product": {},
        "l2": {},
    },
    "fast": {
        "mlp": {"n_steps": 400, "batch_size": 64, "repr_dim": 32, "hidden": 128},
        "inner_product": {"n_steps": 400, "batch_size": 128, "lr": 1e-2, "repr_dim": 32, "hidden": 128},
        "l2": {"n_steps": 500, "batch_size": 128, "lr": 1e-2, "repr_dim": 32, "hidden": 128},
    },
    "grader": {
        "mlp": {"n_steps": 300, "batch_size": 64, "lr": 3e-3, "repr_dim": 32, "hidden": 64},
        "inner_product": {"n_steps": 300, "batch_size": 64, "lr": 1e-2, "hidden": 64},
        "l2": {"n_steps": 500, "batch_size": 128, "lr": 1e-2, "hidden": 64},
    },
}
PRESETS = tuple(_PRESET_CHANGES)
#: ``{parametrisation: TrainingConfig}`` of the ``default`` and ``fast`` presets.
DEFAULT_CONFIGS: dict[str, TrainingConfig] = {
    p: TrainingConfig(parametrisation=p, **c) for p, c in _PRESET_CHANGES["default"].items()
}
FAST_CONFIGS: dict[str, TrainingConfig] = {
    p: TrainingConfig(parametrisation=p, **c) for p, c in _PRESET_CHANGES["fast"].items()
}

#: ``compare``, crl-compare's training run. Why these values: the ``l2`` critic (lecture Sec. 3.2) is the one whose
#: greedy policy reaches goals: on four_rooms with gamma 0.9 the ``mlp`` critic reaches the Pearson target but its
#: greedy policy gets stuck for far goals (about 50% of start-goal pairs). Far goals are rare positives under the
#: uniform data policy, so the data size and the batch (832, about 700 000 negatives a step) matter; batches of 512
#: lost reach (84% at seed 0). The setting was found by measurement (benchmarks/main_job.py, results/main_job.json,
#: 2026-12-17, two CPU cores shared with other jobs): greedy reach trades against the excess loss through the
#: rate (higher rates, or a faster-learning bias b, fit the loss better and reach less), ``repr_dim`` 32 reached more
#: than 64 at the same steps, and the final rate of 5% lowers the end's noise. Measured (seeds 0, 1, 2; one thread):
#: Pearson 0.979 / 0.950 / 0.971, excess loss 2.85% / 2.87% / 2.67%, greedy reach 94.0% / 84.3% / 92.1% (exact-ratio
#: greedy 100%), 19.2-21.3 CPU seconds a run against 47.5-50.1 for the old setting (2000 steps of 1024 with repr_dim
#: 64), alternating, on two cores with nothing else running, 25 Dec 2026 (benchmarks/results/performance/README.md).
COMPARE = TrainingConfig(
    parametrisation="l2", n_steps=1600, batch_size=832, lr=4.5e-3, final_lr_fraction=0.05, repr_dim=32, hidden=256
)

#: ``td``, crl-compare --method td's run. Why 12 000 steps: the bootstrap carries a far goal's value back one
#: Polyak-lagged step at a time, so the logits of far goals converge last. Measured on four_rooms, gamma 0.9, 30 000
#: uniform trajectories of 100 steps, seed 0: at 3000 steps the weighted Pearson with the exact log(Q* / q) is already
#: 0.976 and greedy reach 99.5%, but the logits sit 3.3 nats below the truth on average (far goals up to 4.3); at
#: 12 000 steps Pearson 0.975, reach 100%, mean absolute error 0.11 (max 0.35), 13.0-13.6 s of training on one
#: thread (benchmarks/results/td_default_runs.json, seeds 0-2, load 1.4-1.7; the whole crl-compare --method td
#: command 16.6-17.5 s on two cores with nothing else running, 25 Dec 2026, benchmarks/results/performance/README.md).
TD = TDConfig()


def config_fields(cls: type = TrainingConfig) -> list[str]:
    """The names of a config dataclass's fields, in order."""
    return [f.name for f in dataclasses.fields(cls)]


def resolve_config(parametrisation: str | None = None, preset: str = "default", **overrides: Any) -> TrainingConfig:
    """The ``TrainingConfig`` of a parametrisation (``None``: ``DEFAULT_PARAMETRISATION``) and a per-parametrisation
    preset (``"default"``, ``"fast"`` or ``"grader"``), with ``overrides`` (field names of ``TrainingConfig``;
    ``None`` values are ignored, so "not given" keeps the preset)."""
    parametrisation = parametrisation or DEFAULT_PARAMETRISATION
    if parametrisation not in PARAMETRISATIONS:
        raise ValueError(f"parametrisation must be one of {PARAMETRISATIONS}, got {parametrisation!r}")
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {list(PRESETS)}, got {preset!r}")
    changes = {k: v for k, v in overrides.items() if v is not None}
    unknown = set(changes) - set(config_fields())
    if unknown:
        raise ValueError(f"unknown hyperparameters {sorted(unknown)}; TrainingConfig has {config_fields()}")
    base = TrainingConfig(parametrisation=parametrisation, **_PRESET_CHANGES[preset][parametrisation])
    return dataclasses.replace(base, **changes)


# -- observations (crl-compare --observation; scaffolding.observation_critic) ------------------------------------------
#: ``observation``, crl-compare's training run of a critic on observations (``--observation KIND``), per kind of
#: ``gridworlds.observations``. Measured on four_rooms, gamma 0.9, 30 000 uniform trajectories of 100 steps, seed 0,
#: 20 held-out goals, one thread, on two shared CPU cores (benchmarks/results/observations.json and
#: observations_tuning.json record every run and the machine's load). Why these values: ``coords`` with the one-hot
#: preset's single hidden layer fits the ratio (Pearson 0.975) but its greedy policy reaches only 36% of goals: an MLP
#: on a 2-d input is slow to learn changes over a few cells; two hidden layers give 62%, and four Fourier octaves
#: (``OBSERVATION_CRITIC_OPTIONS``) 93% on seen and 88% on held-out goals (Pearson 0.972 / 0.968), 80 s of CPU.
#: ``pixels``: 8 CNN channels (16 gave the same Pearson at 1.2x the CPU time) and 1500 steps (2000: excess loss 3.6%
#: instead of 5.0%, 20 s more), so a run stays under two minutes; Pearson 0.954 seen, 0.948 held out.
#: ``random_features`` takes the coords network (no Fourier encoding: its inputs have no scale to encode).
OBSERVATION_CONFIGS: dict[str, TrainingConfig] = {
    "coords": TrainingConfig(parametrisation="l2", n_steps=2000, batch_size=1024, repr_dim=64, hidden=256, n_hidden=2),
    "pixels": TrainingConfig(parametrisation="l2", n_steps=1500, batch_size=1024, repr_dim=64, hidden=256, n_hidden=2),
    "random_features": TrainingConfig(
        parametrisation="l2", n_steps=2000, batch_size=1024, repr_dim=64, hidden=256, n_hidden=2
    ),
}
#: Draws of each state's observation averaged by ``ObservationCritic.logit_table`` when the observation is noisy.
OBSERVATION_TABLE_SAMPLES = 32
#: ``ObservationCritic`` options per kind (``frequencies``: the Fourier encoding of vector observations).
OBSERVATION_CRITIC_OPTIONS: dict[str, dict[str, Any]] = {
    "coords": {"frequencies": 4},
    "pixels": {"channels": 8},
    "random_features": {},
}
