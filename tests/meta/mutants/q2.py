"""Q2's catalogued mistakes (``MUTANTS``) and independent correct implementations (``ALTERNATIVES``).

Each entry is a ``Mutant`` (``tests/meta/meta_catalogue.py``): the functions of ``solutions/`` it replaces, or the
text edits it makes to them, and the phrase its failing feedback must contain.
"""

from __future__ import annotations

from mutants import Mutant as M

MUTANTS: list[M] = [
    M(
        "q2-uniform-marginal",
        "q2",
        "bayes",
        "the marginal averages M uniformly instead of weighting by p_sa",
        {
            "future_marginal": """
def future_marginal(M, p_sa):
    M, p_sa = check_occupancy_and_data(M, p_sa)
    return M.mean(axis=(0, 1))
"""
        },
        cause="weight every row M[s, a] by p_sa[s, a]",
    ),
    M(
        "q2-classifier-inverted",
        "q2",
        "bayes",
        "C* = 1 / (1 + R) (the probability of 'negative')",
        {
            "bayes_optimal_classifier": """
def bayes_optimal_classifier(M, p_sa):
    M, p_sa = check_occupancy_and_data(M, p_sa)
    m = future_marginal(M, p_sa)[None, None, :]
    return m / (M + m)
"""
        },
        cause="probability of 'positive'",
    ),
    M(
        "q2-bce-unweighted-mean",
        "q2",
        "bayes",
        "the exact loss is a plain mean over (s, a, g) entries",
        {
            "expected_bce": """
def expected_bce(logits, M, p_sa):
    M, p_sa = check_occupancy_and_data(M, p_sa)
    logits = np.asarray(logits, dtype=np.float64)
    m = future_marginal(M, p_sa)
    return float(np.mean(M * np.logaddexp(0, -logits) + m[None, None, :] * np.logaddexp(0, logits)))
"""
        },
        cause="weighted equally",
    ),
    M(
        "q2-ratio-nan-where-zero",
        "q2",
        "bayes",
        "R = M / m without handling m = 0 (NaN for 0 / 0)",
        {
            "density_ratio": """
def density_ratio(M, p_sa):
    M, p_sa = check_occupancy_and_data(M, p_sa)
    with np.errstate(divide="ignore", invalid="ignore"):
        return M / future_marginal(M, p_sa)[None, None, :]
"""
        },
        cause="0 / 0 is NaN",
    ),
    M(
        "q2-plain-mean-is-log-ratio",
        "q2",
        "bayes",
        "plain_mean_optimum returns log R (the equally weighted optimum)",
        {
            "plain_mean_optimum": """
def plain_mean_optimum(M, p_sa, batch_size):
    with np.errstate(divide="ignore"):
        return np.log(density_ratio(M, p_sa))
"""
        },
        cause="B - 1 times the weight",
    ),
]

ALTERNATIVES: list[M] = [
    M(
        "q2-alt-bce-where",
        "q2",
        "bayes",
        "expected_bce with np.where masks and a marginal by matrix product",
        {
            "expected_bce": """
def expected_bce(logits, M, p_sa):
    M, p_sa = check_occupancy_and_data(M, p_sa)
    logits = np.asarray(logits, dtype=np.float64)
    S, A, _ = M.shape
    m = p_sa.reshape(-1) @ M.reshape(S * A, S)
    w_pos, w_neg = p_sa[:, :, None] * M, p_sa[:, :, None] * m
    with np.errstate(invalid="ignore"):
        pos = np.where(w_pos > 0, w_pos * np.logaddexp(0.0, -logits), 0.0)
        neg = np.where(w_neg > 0, w_neg * np.logaddexp(0.0, logits), 0.0)
    return float(pos.sum() + neg.sum())
"""
        },
    ),
]
