# Q5 student file. Fill in every block marked TODO; keep the names, signatures and docstrings.
# ruff: noqa: F401, F841
r"""Question 5: the geometry of the L2 critic.

With the ``l2`` parametrisation ``f(s, a, g) = b - ||phi(s, a) - psi(g)||^2`` (lecture Eq. 11 with the bias of
CONVENTIONS.md), the greedy action ``argmax_a f(s, a, g)`` is the action whose representation ``phi(s, a)`` lies
*closest* to the goal's ``psi(g)``: greedy planning, but in representation space (lecture Sec. 3.2). Because the critic
learns ``log R``, two states that are hard to travel between (a wall in the way) get distant representations, and
greedy steps in representation space go around walls, where greedy steps in ``(row, col)`` walk into them.
Interpolating between ``psi(start)`` and ``psi(goal)`` and mapping each point to its nearest state gives waypoints
(lecture Sec. 3.2, "Interpolation").

Functions here accept numpy arrays or torch tensors; ``l2_logits`` returns the type of its input, the others numpy.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from gridworlds.exact import TIE_TOLERANCE
from scaffolding import geometry
from scaffolding.checks import check_pair, check_representations, check_segment, is_torch, to_numpy


# -- Q5.1 -----------------------------------------------------------------------------------------------------------
def l2_logits(phi: Any, psi: Any, bias: float | Any = 0.0) -> Any:
    """Pairwise L2 logits ``L[i, j] = bias - ||phi[i] - psi[j]||^2``, shape ``(B, B')``.

    Args:
        phi: ``(B, d)`` state-action representations (numpy array or torch tensor).
        psi: ``(B', d)`` goal representations, same type as ``phi``.
        bias: the scalar ``b`` (a float or a 0-d tensor).

    Returns:
        ``(B, B')``, numpy if the inputs are numpy, torch (differentiable) if they are torch. Entries are ``<= bias``
        (squared distances are clamped at 0 against rounding).
    """
    check_pair(phi, psi)
    if phi.ndim != 2 or psi.ndim != 2 or phi.shape[1] != psi.shape[1]:
        raise ValueError(
            f"phi must be (B, d) and psi (B', d) with the same d, got {tuple(phi.shape)} and {tuple(psi.shape)}"
        )
    # TODO (Q5 l2_logits): write this block, then delete the raise below.
    # Contract: (B, B') of the input's kind (numpy in, numpy out; torch in, differentiable torch out). Every entry <=
    #   bias, also where rounding would make a squared distance slightly negative. No (B, B', d) temporary: B = 2048, B'
    #   = 1024, d = 128 runs within the grader's 2 GB memory limit.
    # Guide: Eq. 11 with a bias, for all B B' pairs without a (B, B', d) temporary: which parts of a squared distance
    #   depend on one side only? Rounding can make a tiny distance negative. Use only operations that numpy arrays and
    #   torch tensors share, so one code serves both.
    raise NotImplementedError("Q5 l2_logits is not implemented yet: see the TODO above")


def greedy_action_in_representation(phi_sa: Any, psi_g: Any) -> Any:
    """The action whose representation is closest to the goal: ``argmin_a ||phi(s, a) - psi(g)||^2``.

    Two shapes are accepted:

    * ``phi_sa`` ``(A, d)`` (one state's actions) and ``psi_g`` ``(d,)`` (one goal): returns an ``int``;
    * ``phi_sa`` ``(S, A, d)`` and ``psi_g`` ``(G, d)``: returns an int64 numpy array ``(S, G)`` of actions.

    Ties (the course's one tie rule, CONVENTIONS.md): actions whose squared distance lies within
    ``gridworlds.exact.TIE_TOLERANCE`` (1e-10, absolute) of the smallest count as tied, and the lowest index among
    them wins. So equidistant actions give the lowest index however the distances are rounded, and a real difference
    (1e-7, say) is never a tie. This is ``argmax_a`` of the ``l2`` critic for any bias.
    """
    phi_np, psi_np, single = check_representations(phi_sa, psi_g)  # the single form as a batch of one
    # TODO (Q5 greedy_action_in_representation): write this block, then delete the raise below.
    # Contract: an int (single form) or int64 (S, G) (batch form). Ties: the lowest action among those within
    #   TIE_TOLERANCE (1e-10) of the smallest squared distance. Vectorised: S = G = 1000, A = 5, d = 8 finishes within
    #   10 s (no Python loop over (s, g) pairs).
    # Guide: lecture Sec. 3.2, the actor: by Eq. 11 the argmax of the logit is the nearest phi. Get all squared
    #   distances between every (s, a) and every goal at once and pick the closest action per (s, g). Two actions at the
    #   same distance in exact arithmetic can come out of any floating-point formula a few 1e-16 apart, in either order:
    #   a plain argmin would let rounding pick the action. Apply the tie rule instead.
    raise NotImplementedError("Q5 greedy_action_in_representation is not implemented yet: see the TODO above")


def l2_as_inner_product(phi: np.ndarray, psi: np.ndarray, bias: float) -> tuple[np.ndarray, np.ndarray]:
    """Rewrite the L2 critic as an inner-product critic in ``d + 2`` dimensions (notes, Sec. 4.1).

    Returns ``(phi_plus, psi_plus)``, numpy ``(B, d + 2)`` and ``(B', d + 2)``, with
    ``phi_plus @ psi_plus.T == bias - ||phi[i] - psi[j]||^2`` for every ``i, j``; ``phi_plus`` may depend only on
    ``phi`` and ``bias``, ``psi_plus`` only on ``psi`` (so the construction works pair by pair).
    """
    phi, psi = to_numpy(phi, "phi"), to_numpy(psi, "psi")
    if phi.ndim != 2 or psi.ndim != 2 or phi.shape[1] != psi.shape[1]:
        raise ValueError(f"phi must be (B, d) and psi (B', d) with the same d, got {phi.shape} and {psi.shape}")
    # TODO (Q5 l2_as_inner_product): write this block, then delete the raise below.
    # Contract: float64 (B, d + 2) and (B', d + 2); the inner products equal the L2 logits to 1e-9 (relative).
    # Guide: an inner product is a sum of products of one coordinate from each side. Write the L2 logit as such a sum:
    #   how many extra coordinates do the terms that involve only one side need (the contract says)?
    raise NotImplementedError("Q5 l2_as_inner_product is not implemented yet: see the TODO above")


# -- Q5.3 understanding: every finite table is an L2 table -----------------------------------------------------------
def l2_embedding(F: Any) -> tuple[np.ndarray, np.ndarray, float]:
    """An exact L2 representation of a given logit table (notes, Sec. 4.1): ``(phi, psi, b)`` with

        b - ||phi[i] - psi[j]||^2 == F[i, j]      for every i, j,

    ``phi`` ``(B, d)``, ``psi`` ``(B', d)`` float64 and ``b`` a float, in a dimension ``d <= rank(F) + 2``, where
    ``rank(F)`` is the numerical rank (``np.linalg.matrix_rank``'s default tolerance). ``F`` is any finite ``(B, B')``
    table, for instance the exact ``log R`` reshaped to ``(S * A, S)``.
    """
    F = to_numpy(F, "F")
    if F.ndim != 2 or F.size == 0 or not np.all(np.isfinite(F)):
        raise ValueError(f"F must be a finite, non-empty (B, B') table, got shape {F.shape}")
    # TODO (Q5 l2_embedding): write this block, then delete the raise below.
    # Contract: float64 phi (B, d) and psi (B', d) with one d <= rank(F) + 2, and a Python float b. b - ||phi_i -
    #   psi_j||^2 equals F[i, j] within 1e-8 (1 + max |F|) for every pair, the squared distance computed as the squared
    #   norm of the difference; this holds for entries as large as 1e4. The all-zero table (rank 0) gets d <= 2.
    # Guide: expand the squared distance into b, a term of phi_i alone, a term of psi_j alone and a cross term. A
    #   factorisation of F at its rank can supply the cross term; what must then hold for everything else to be the one
    #   constant b, and what can the extra dimensions the contract allows do about it? Keep the representations of the
    #   size of F, or rounding grows with b.
    raise NotImplementedError("Q5 l2_embedding is not implemented yet: see the TODO above")


# -- Q5.2 interpolation ---------------------------------------------------------------------------------------------
def interpolate(psi_start: Any, psi_goal: Any, n_waypoints: int) -> np.ndarray:
    """``n_waypoints`` evenly spaced points on the segment from ``psi_start`` to ``psi_goal``, endpoints included:
    ``(1 - alpha_k) psi_start + alpha_k psi_goal`` with ``alpha_k = k / (n_waypoints - 1)``. Returns ``(n, d)``."""
    start, goal = check_segment(psi_start, psi_goal, n_waypoints)
    # TODO (Q5 interpolate): write this block, then delete the raise below.
    # Contract: float64 (n_waypoints, d); row 0 is psi_start and the last row psi_goal exactly; evenly spaced.
    # Guide: lecture Sec. 3.2, interpolation: one mixing weight per waypoint, from 0 to 1 in equal steps, broadcast
    #   against the two endpoints (no loop).
    raise NotImplementedError("Q5 interpolate is not implemented yet: see the TODO above")


def nearest_states(points: Any, psi_all: Any) -> np.ndarray:
    """For each point the state whose ``psi`` is nearest in L2, ``(n,)`` int64.

    Ties as in ``greedy_action_in_representation``: states whose squared distance lies within
    ``gridworlds.exact.TIE_TOLERANCE`` (1e-10) of the smallest count as tied, and the lowest state index wins.

    Args:
        points: ``(n, d)``; psi_all: ``(S, d)``, the representation of every state.
    """
    points, psi_all = to_numpy(points, "points"), to_numpy(psi_all, "psi_all")
    if points.ndim != 2 or psi_all.ndim != 2 or points.shape[1] != psi_all.shape[1]:
        raise ValueError(f"points must be (n, d) and psi_all (S, d), got {points.shape} and {psi_all.shape}")
    # TODO (Q5 nearest_states): write this block, then delete the raise below.
    # Contract: int64 (n,); ties: the lowest state among those within TIE_TOLERANCE (1e-10) of the smallest squared
    #   distance; vectorised.
    # Guide: the pairwise squared distances between the points and every state's representation are one call of a
    #   function you wrote; pick the closest state per point with the same tie rule as the greedy action.
    raise NotImplementedError("Q5 nearest_states is not implemented yet: see the TODO above")


def waypoints(psi_all: Any, start: int, goal: int, n_waypoints: int) -> np.ndarray:
    """Waypoint states from ``start`` to ``goal`` (given: ``scaffolding.geometry.waypoints`` with your
    ``interpolate`` and ``nearest_states``); begins at ``start`` and ends at ``goal``."""
    return geometry.waypoints(psi_all, start, goal, n_waypoints, module=sys.modules[__name__])


def coordinate_greedy_policy(P: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Greedy steps in ``(row, col)`` for comparison (given: ``scaffolding.geometry.coordinate_greedy_policy``)."""
    return geometry.coordinate_greedy_policy(P, cells, module=sys.modules[__name__])
