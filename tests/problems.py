"""Test helpers: small seeded problems the graded tests share, built from ``gridworlds`` (never from student code),
and independent cross-checks of ``gridworlds.exact`` that follow its 0/0 rule (``R = 0`` where ``M = 0``, ``inf``
where ``M > 0 = m``; never NaN).

The last section declares how a graded test's chance failures are bounded (``FalseNegativeDesign``): each test module
lists its own in ``FALSE_NEGATIVE_DESIGNS``, and ``benchmarks/false_negative_design.py`` collects them.

Importable as ``problems`` from any test: ``tests/conftest.py`` puts ``tests/`` on ``sys.path``."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np

import gridworlds
from gridworlds import exact


@cache
def grid(layout: str = "open", size: int | None = 3, slip: float = 0.0):
    """``(env, P)`` of a named layout; ``open`` takes ``size``."""
    kwargs = {"size": size} if layout == "open" else {}
    env = gridworlds.make(layout, slip=slip, **kwargs)
    return env, np.asarray(env.unwrapped.P, dtype=np.float64)


def random_policy(S: int, A: int, seed: int, floor: float = 0.05) -> np.ndarray:
    """A seeded random policy ``(S, A)`` with every probability at least ``floor / A`` (so every action is tried)."""
    rng = np.random.default_rng(seed)
    pi = rng.dirichlet(np.ones(A), size=S)
    return (1 - floor) * pi + floor / A


def random_mdp(S: int, A: int, seed: int, zeros: float = 0.0) -> np.ndarray:
    """A seeded random transition tensor ``(S, A, S)``; a fraction ``zeros`` of entries is set to 0 (rows renormalised,
    each row keeps at least one positive entry)."""
    rng = np.random.default_rng(seed)
    P = rng.random((S, A, S)) ** 3
    if zeros:
        mask = rng.random((S, A, S)) < zeros
        mask[..., 0] &= ~mask.all(axis=-1)
        P[mask] = 0.0
    return P / P.sum(axis=-1, keepdims=True)


def occupancy(P: np.ndarray, pi: np.ndarray, gamma: float) -> np.ndarray:
    """``M`` ``(S, A, S)`` by the package's linear solve (``gridworlds.exact.discounted_occupancy``)."""
    return exact.discounted_occupancy(P, pi, gamma)


def occupancy_by_power_series(P: np.ndarray, pi: np.ndarray, gamma: float, tol: float = 1e-14) -> np.ndarray:
    """``M`` ``(S, A, S)`` by summing the series of its definition until a term's mass drops below ``tol``.

    ``M = (1 - gamma) sum_k gamma^k P P_pi^k``: an independent cross-check of the linear solve (no inverse). Cost
    ``O(log(tol) / log(gamma))`` products of ``(S * A, S)`` by ``(S, S)``.
    """
    gamma = exact.check_gamma(gamma)
    P = exact.check_transitions(P)
    P_pi = np.einsum("sa,sax->sx", np.asarray(pi, dtype=np.float64), P)
    M, term, weight = np.zeros_like(P), P.copy(), 1.0 - gamma
    while weight > tol:
        M += weight * term
        term = term @ P_pi
        weight *= gamma
    return M


def ratio_by_definition(M: np.ndarray, p_sa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(m, R)`` straight from CONVENTIONS.md's definitions, written apart from ``gridworlds.exact`` (an einsum and
    an explicit case split) but with its 0/0 rule: ``R = 0`` where ``M = 0``, ``inf`` where ``M > 0 = m``."""
    M = np.asarray(M, dtype=np.float64)
    m = np.einsum("sa,sax->x", p_sa, M)
    reached = np.broadcast_to(m > 0, M.shape)
    R = np.where(M > 0, np.inf, 0.0)
    R[reached] = (M / np.where(m > 0, m, 1.0)[None, None, :])[reached]
    return m, R


# -- false-negative designs ------------------------------------------------------------------------------------------
#: The threshold, in standard errors, of a design that does not use its test module's own ``Z``.
DEFAULT_Z = 5.0


@dataclass(frozen=True)
class FalseNegativeDesign:
    """How often a correct submission can fail the graded test ``test`` by chance, declared beside the test.

    A test module lists its designs in a module-level ``FALSE_NEGATIVE_DESIGNS``; nothing in grading reads them.
    ``benchmarks/false_negative_design.py`` imports the test modules of the registry's questions, collects the lists
    and writes the table of designed against measured rates into ``tests/GRADER_NOTES.md``.

    - ``compute()`` returns ``(statistic, threshold, rate)``: the statistic with its law for a correct submission,
      the threshold as words, and an upper bound on the probability that a correct submission fails (a float). It is
      called only by the benchmark, so it may build the test's problems and call the test module's helpers.
    - ``criteria`` (training tests, whose learned table has no closed-form law): maps the learned tables of one
      simulated grading to ``{name: (value, threshold, sign)}``, ``sign = +1`` for "value >= threshold" and ``-1``
      for "value <= threshold"; the benchmark reports each criterion's margin across seeds.
    """

    test: str
    compute: Callable[[], tuple[str, str, float]] | None = None
    criteria: Callable[[list[np.ndarray]], dict[str, tuple[float, float, int]]] | None = None


def exact_design(test: str, what: str) -> FalseNegativeDesign:
    """A test that leaves nothing to chance: it checks ``what`` exactly (designed rate 0)."""
    return FalseNegativeDesign(test, lambda: (what, "exact (no tolerance on chance)", 0.0))


def collision_design(test: str, what: str) -> FalseNegativeDesign:
    """A test whose only chance failure is two seeds giving the same draws (designed rate 1e-30)."""
    return FalseNegativeDesign(test, lambda: (what, "two draws with different seeds must differ", 1e-30))


def binomial_outside(n: np.ndarray | int, p: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """``Pr(|X / n - p| > tol)`` for ``X ~ Binomial(n, p)``, exactly, elementwise (0 where ``p`` is 0 or 1)."""
    from scipy import stats  # only the benchmark calls this: the graded tests do not import scipy for it

    n, p, tol = np.broadcast_arrays(np.asarray(n, dtype=float), np.asarray(p, dtype=float), np.asarray(tol, float))
    above = stats.binom.sf(np.floor(n * (p + tol) + 1e-9), n, p)
    below = stats.binom.cdf(np.ceil(n * (p - tol) - 1e-9) - 1, n, p)
    return np.where((p > 0) & (p < 1), above + below, 0.0)


def z_outside(n: int, p: float, z: float = DEFAULT_Z) -> float:
    """``Pr(|X - n p| / sqrt(n p (1 - p)) > z)`` for ``X ~ Binomial(n, p)``."""
    return float(binomial_outside(n, p, z * math.sqrt(p * (1 - p) / n)))
