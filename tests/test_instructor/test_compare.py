"""crl-compare end to end on a tiny configuration: the files CONVENTIONS.md promises, an exact side anyone can
recompute, and a command line derived from the settings' dataclasses."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import problems
import pytest

from crl_compare import cli
from scaffolding import config as presets
from scaffolding.config import TDConfig, TrainingConfig

TINY = [
    "--layout", "open", "--gamma", "0.8", "--slip", "0.1", "--n-trajectories", "200", "--length", "20",
    "--n-steps", "60", "--seed", "3", "--quiet", "--state", "4", "--goal", "0",
]  # fmt: skip


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    assert cli.main([*TINY, "--out", str(out)]) == 0
    return out


def test_writes_metrics_tables_and_figure(outputs):
    metrics = json.loads((outputs / "metrics.json").read_text())
    for key in (
        "pearson",
        "spearman",
        "excess_loss",
        "reach_rate_learned",
        "reach_rate_exact_ratio",
        "reach_rate_optimal",
        "total_seconds",
    ):
        assert np.isfinite(metrics[key]), key
    config = metrics["config"]
    assert config["layout"] == "open" and config["gamma"] == 0.8 and config["n_steps"] == 60
    image = (outputs / "comparison.png").read_bytes()
    assert image[:8] == b"\x89PNG\r\n\x1a\n" and len(image) > 50_000
    with np.load(outputs / "tables.npz") as tables:
        assert {"logits", "log_ratio", "P", "pi", "gamma", "p_sa", "cells", "walls"} <= set(tables.files)
        cells, walls = tables["cells"], tables["walls"]
        assert cells.shape == (tables["P"].shape[0], 2) and not walls[cells[:, 0], cells[:, 1]].any()


def test_exact_side_recomputes_independently(outputs):
    with np.load(outputs / "tables.npz") as t:
        P, pi, gamma, p_sa, log_ratio, logits = (t[k] for k in ("P", "pi", "gamma", "p_sa", "log_ratio", "logits"))
    # The power series of CONVENTIONS.md's definition, not the package's solver; loss and Pearson written out here.
    M = problems.occupancy_by_power_series(P, pi, float(gamma))
    m = np.einsum("sa,sax->x", p_sa, M)
    np.testing.assert_allclose(log_ratio, np.log(M / m), atol=1e-9)
    metrics = json.loads((outputs / "metrics.json").read_text())
    w = (p_sa[:, :, None] * m[None, None, :]).ravel()
    x, y = logits.ravel(), log_ratio.ravel()
    mx, my = w @ x / w.sum(), w @ y / w.sum()
    pearson = (w * (x - mx)) @ (y - my) / np.sqrt((w * (x - mx)) @ (x - mx) * ((w * (y - my)) @ (y - my)))
    assert metrics["pearson"] == pytest.approx(pearson, abs=1e-9)

    def bce(f):
        positives = p_sa[:, :, None] * M * np.logaddexp(0, -f)
        negatives = p_sa[:, :, None] * m * np.logaddexp(0, f)
        return float(positives.sum() + negatives.sum())

    assert metrics["loss_bayes_optimal"] == pytest.approx(bce(log_ratio), rel=1e-10)
    assert metrics["excess_loss"] == pytest.approx(bce(logits) / bce(log_ratio) - 1, rel=1e-8)
    assert metrics["excess_loss"] > 0  # the Bayes-optimal loss is a floor


def test_bad_implementation_is_a_clear_error(tmp_path, capsys):
    assert cli.main(["--impl", str(tmp_path), "--quiet"]) == 2
    assert "has no critic.py" in capsys.readouterr().err
    assert cli.main(["--impl", str(tmp_path / "nowhere"), "--quiet"]) == 2
    assert "neither a directory nor an importable package" in capsys.readouterr().err


def test_every_training_field_is_an_option_with_the_compare_default():
    settings, config, td_config = cli.parse_args([])
    assert config == presets.COMPARE and settings == cli.CompareSettings() and td_config == presets.TD
    changes = {"lr": "0.01", "n_hidden": "2", "logsumexp_penalty": "0.5", "n_steps": "7", "n_threads": "None"}
    _, config, _ = cli.parse_args([arg for k, v in changes.items() for arg in ("--" + k.replace("_", "-"), v)])
    assert (config.lr, config.n_hidden, config.logsumexp_penalty, config.n_steps, config.n_threads) == (
        0.01,
        2,
        0.5,
        7,
        None,
    )
    training_names = {f.name for f in dataclasses.fields(TrainingConfig)}
    settings_names = {f.name for f in dataclasses.fields(cli.CompareSettings)}
    assert not training_names & settings_names, "a setting with two homes"
    # The names used before the command line was derived still work.
    _, config, _ = cli.parse_args(["--steps", "9", "--threads", "2"])
    assert (config.n_steps, config.n_threads) == (9, 2)


def test_method_td_takes_its_options_from_tdconfig():
    """--method td: every TDConfig field is an option; the shared ones (--n-steps, ...) set the TD critic's, the MC
    critic's keep the compare preset; an option of the other method is an error, not silently ignored."""
    argv = ["--method", "td", "--n-steps", "2000", "--lr", "0.02", "--tau", "0.05", "--no-decay"]
    argv += ["--goals-per-transition", "2"]
    _, config, td_config = cli.parse_args(argv)
    assert td_config == TDConfig(n_steps=2000, lr=0.02, tau=0.05, decay=False, goals_per_transition=2)
    assert config.n_steps == presets.COMPARE.n_steps and config.lr == presets.COMPARE.lr
    _, _, td_config = cli.parse_args(["--method", "td", "--batch-size", "64"])
    assert td_config == dataclasses.replace(presets.TD, batch_size=64)
    td_names = {f.name for f in dataclasses.fields(TDConfig)}
    settings_names = {f.name for f in dataclasses.fields(cli.CompareSettings)}
    assert not td_names & settings_names, "a setting with two homes"


def test_an_option_of_the_other_method_is_refused(capsys):
    for argv, phrase in (
        (["--method", "td", "--hidden", "8"], "--hidden do(es) not apply to --method td"),
        (["--tau", "0.1"], "--tau do(es) not apply to --method mc"),
    ):
        with pytest.raises(SystemExit):
            cli.parse_args(argv)
        assert phrase in capsys.readouterr().err, argv


def test_bad_values_are_clear_errors(capsys):
    for argv, phrase in (
        (["--n-steps", "ten"], "--n_steps expects int"),
        (["--parametrisation", "cnn"], "parametrisation must be one of"),
        (["--html"], "give --out DIR"),
    ):
        with pytest.raises(SystemExit):
            cli.parse_args(argv)
        assert phrase in capsys.readouterr().err, argv


def test_html_writes_the_explorer_page(outputs):
    settings = cli.CompareSettings(out=outputs, html=True)
    path = cli._write_explorer(settings.out)
    assert path == outputs / "explorer.html" and path.read_text().lstrip().lower().startswith("<!doctype html")
