"""crl-compare on sampled goals (crl_compare.large_map): on a small map forced onto the sparse path, the exact goal
columns equal the dense ExactTruth's and the metrics equal the dense computation restricted to the same goals; the
learned columns are logit_table's; a tiny run on large_maze writes its three files without ever building a dense
table."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

import gridworlds
from crl_compare import cli, large_map, scoring
from gridworlds import exact
from gridworlds.metrics import weighted_pearson, weighted_spearman
from scaffolding.config import TrainingConfig

TINY = TrainingConfig(n_steps=25, batch_size=64, repr_dim=8, hidden=32, n_hidden=1, lr=1e-2, seed=3)
SMALL = cli.CompareSettings(
    layout="four_rooms", slip=0.1, n_trajectories=300, length=30, horizon=40, quiet=True, impl="solutions"
)

#: Spearman's mid-ranks move where the sparse and the dense solve round equal log R entries (ties) apart: 1e-6.
_TOLERANCE = {"spearman": 1e-6}


@pytest.fixture(autouse=True)
def one_thread():
    """One torch thread, as everything trained or timed here (the machine is shared)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture
def no_dense_tables(monkeypatch):
    """Every GridWorldEnv above its limit: building a dense P or reading one is an error."""
    monkeypatch.setattr(gridworlds.GridWorldEnv, "dense_limit_bytes", 0)

    def refuse(self):
        raise AssertionError("a dense (S, A, S) transition table was built")

    monkeypatch.setattr(gridworlds.GridWorldEnv, "_build_transitions", refuse)


def _dense_truth(settings: cli.CompareSettings, p_sa: np.ndarray, gamma: float) -> tuple[exact.ExactTruth, np.ndarray]:
    env = gridworlds.make(settings.layout, slip=settings.slip)
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    return exact.ExactTruth(env.P, pi, gamma, p_sa), env.P


def _dense_metrics(truth: exact.ExactTruth, logits: np.ndarray, goals: np.ndarray, horizon: int) -> dict:
    """The metrics computed from the dense tables, then restricted to the goal columns ``goals``."""
    positive, negative = (w[:, :, goals] for w in exact.loss_weights(truth.M, truth.p_sa))
    log_R, weights = truth.log_R[:, :, goals], truth.weights[:, :, goals]
    with np.errstate(divide="ignore"):
        optimal = exact.greedy_actions(np.log(exact.optimal_goal_q(truth.P, truth.gamma)))

    def reach(actions: np.ndarray) -> float:  # (S, S) action table over all goals
        H = exact.reach_probability(truth.P, actions, horizon)[:, goals]
        return float(H[np.arange(H.shape[0])[:, None] != goals[None, :]].mean())

    loss, bayes = exact.class_loss(logits, positive, negative), exact.class_loss(log_R, positive, negative)
    full = np.zeros(truth.M.shape)  # the learned columns placed in an (S, A, S) table for the dense greedy
    full[:, :, goals] = logits
    return {
        "pearson": weighted_pearson(logits, log_R, weights),
        "spearman": weighted_spearman(logits, log_R, weights),
        "loss_learned": loss,
        "loss_bayes_optimal": bayes,
        "excess_loss": loss / bayes - 1.0,
        "reach_rate_learned": reach(exact.greedy_actions(full)),
        "reach_rate_exact_ratio": reach(exact.greedy_actions(truth.log_R)),
        "reach_rate_optimal": reach(optimal),
    }


def test_collect_trajectories_on_the_sparse_rows_draws_the_same_data():
    env = gridworlds.make("four_rooms", slip=0.2)
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    dense = gridworlds.collect_trajectories(env, pi, 500, 40, 7)
    env.dense_limit_bytes = 0
    sparse = gridworlds.collect_trajectories(env, pi, 500, 40, 7)
    assert np.array_equal(dense.states, sparse.states) and np.array_equal(dense.actions, sparse.actions)


def test_forced_sparse_run_matches_the_dense_truth_on_its_goals(no_dense_tables, monkeypatch):
    settings = dataclasses.replace(SMALL, goals=12)
    result = cli.run(settings, TINY)
    tables, metrics = result["tables"], result["metrics"]
    goals = large_map.choose_goals(104, 12, TINY.seed)
    assert np.array_equal(tables["goals"], goals) and metrics["goals"] == goals.tolist()
    assert tables["logits"].shape == tables["log_ratio"].shape == (104, 5, 12)
    assert result["env"]._P is None  # the run never built the dense table
    monkeypatch.undo()  # dense tables allowed again: the dense truth, for comparison
    truth, P = _dense_truth(settings, tables["p_sa"], TINY.gamma)
    np.testing.assert_allclose(tables["M"], truth.M[:, :, goals], rtol=0, atol=1e-10)
    np.testing.assert_allclose(tables["m"], truth.m, rtol=0, atol=1e-10)
    finite = np.isfinite(truth.log_R[:, :, goals])
    assert np.array_equal(np.isfinite(tables["log_ratio"]), finite)
    np.testing.assert_allclose(tables["log_ratio"][finite], truth.log_R[:, :, goals][finite], rtol=0, atol=1e-10)
    expected = _dense_metrics(truth, tables["logits"], goals, settings.horizon)
    for key, value in expected.items():
        assert metrics[key] == pytest.approx(value, rel=_TOLERANCE.get(key, 1e-9), abs=1e-12), key
    # The optimal actions on log Q* are the dense optimal policy's on this map.
    assert np.array_equal(tables["optimal_policy"], truth.optimal_actions[:, goals])


def test_all_goals_give_the_dense_score():
    """With K = S the sampled-goal metrics are crl_compare.cli.score's (the reach of the optimal policy aside)."""
    env = gridworlds.make("maze", slip=0.1)
    pi = gridworlds.uniform_policy(env.n_states, env.n_actions)
    p_sa = gridworlds.empirical_sa_distribution(gridworlds.collect_trajectories(env, pi, 200, 30, 0))
    truth = exact.ExactTruth(env.P, pi, 0.8, p_sa)
    rng = np.random.default_rng(1)
    logits = np.where(np.isfinite(truth.log_R), truth.log_R, -30.0) + rng.normal(0, 0.5, truth.M.shape)
    goals = np.arange(env.n_states)
    sampled = scoring.score(large_map.GoalTruth(env.P_sparse, pi, 0.8, p_sa, goals), logits, 30)
    dense = cli.score(truth, logits, 30)
    for key in dense:
        if key != "reach_rate_optimal":
            assert sampled[key] == pytest.approx(dense[key], rel=_TOLERANCE.get(key, 1e-9), abs=1e-12), key


def test_goal_logits_are_the_logit_table_columns():
    critic_module = __import__("solutions.critic", fromlist=["Critic"])
    for parametrisation in ("mlp", "inner_product", "l2"):
        torch.manual_seed(0)
        critic = critic_module.Critic(30, 5, parametrisation, 8, 16, 1)
        goals = np.array([0, 3, 17, 29])
        np.testing.assert_allclose(
            large_map.goal_logits(critic, goals), critic.logit_table()[:, :, goals], rtol=1e-5, atol=1e-5
        )
    old = large_map.PAIRWISE_FLOATS
    try:  # one row per chunk: still the same columns
        large_map.PAIRWISE_FLOATS = 1
        np.testing.assert_allclose(
            large_map.goal_logits(critic, goals), critic.logit_table()[:, :, goals], rtol=1e-5, atol=1e-5
        )
    finally:
        large_map.PAIRWISE_FLOATS = old


def test_choose_goals_is_seeded_and_checked():
    assert np.array_equal(large_map.choose_goals(10**4, 50, 0), large_map.choose_goals(10**4, 50, 0))
    assert not np.array_equal(large_map.choose_goals(10**4, 50, 0), large_map.choose_goals(10**4, 50, 1))
    assert len(set(large_map.choose_goals(20, 20, 0).tolist())) == 20
    for k in (0, 21, 2.5):
        with pytest.raises(ValueError, match="--goals"):
            large_map.choose_goals(20, k, 0)


def test_a_tiny_large_maze_run_writes_its_files_without_a_dense_table(tmp_path, monkeypatch, capsys):
    def refuse(self):
        raise AssertionError("a dense (S, A, S) transition table was built")

    monkeypatch.setattr(gridworlds.GridWorldEnv, "_build_transitions", refuse)
    argv = ["--layout", "large_maze", "--goals", "3", "--n-trajectories", "200", "--length", "20", "--n-steps", "3"]
    argv += ["--batch-size", "32", "--hidden", "16", "--repr-dim", "8", "--horizon", "1000", "--n-threads", "1"]
    argv += ["--impl", "solutions", "--quiet", "--out", str(tmp_path), "--html"]
    assert cli.main(argv) == 0
    assert "compared on 3 sampled goals" in capsys.readouterr().out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["n_states"] == 10**4 and metrics["n_goals"] == 3 and metrics["config"]["horizon"] == 1000
    assert metrics["reach_rate_optimal"] == pytest.approx(1.0)  # the maze is connected and moves are deterministic
    with np.load(tmp_path / "tables.npz") as npz:
        assert npz["logits"].shape == npz["log_ratio"].shape == (10**4, 5, 3)
        assert tuple(npz["P_shape"]) == (5 * 10**4, 10**4) and "P" not in npz.files
    assert (tmp_path / "comparison.png").stat().st_size > 0
    # the explorer's page, built from the sparse rows (its browser test: test_explorer.py, on a map with a dense truth)
    page = (tmp_path / "explorer.html").read_text()
    payload = json.loads(page.split('id="crl-data">', 1)[1].split("</script>", 1)[0])
    assert payload["n_states"] == 10**4 and payload["goals"] == metrics["goals"] and len(payload["cells"]) == 10**4
    # Other methods need the dense P: a clear error before any training.
    monkeypatch.setattr(cli, "train", None)  # would fail if reached
    argv = ["--layout", "large_maze", "--n-trajectories", "10", "--out", str(tmp_path), "--method", "td"]
    assert cli.main(argv) == 2
    assert "sampled goals" in capsys.readouterr().err


def test_a_map_above_the_dense_limit_samples_100_goals_by_itself(no_dense_tables, monkeypatch):
    seen = {}

    def fake_train(settings, config, dataset, env=None, held_out=None, goals=None):
        seen["goals"] = goals
        logits = np.random.default_rng(0).normal(size=(dataset.n_states, dataset.n_actions, len(goals)))
        return logits, {"loss": [1.0]}, 0.0

    monkeypatch.setattr(cli, "train", fake_train)
    result = cli.run(SMALL, TINY)  # no --goals: four_rooms is above the (lowered) limit
    assert np.array_equal(seen["goals"], large_map.choose_goals(104, large_map.DEFAULT_GOALS, TINY.seed))
    assert result["metrics"]["n_goals"] == large_map.DEFAULT_GOALS == 100
    assert result["metrics"]["excess_loss"] > 0  # noise is not Bayes-optimal
