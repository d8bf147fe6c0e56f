"""The critic's network plumbing (given): one-hot inputs, MLPs and ``CriticBase``.

A student's ``critic.Critic`` subclasses ``CriticBase`` and writes the logits (``pairwise`` and ``forward``); the
networks, the input checks and ``logit_table`` are here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .config import PARAMETRISATIONS


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers of the given sizes with ReLU between them (none after the last). The ReLUs work in place on the
    preceding layer's output (the same values; no second copy of the hidden layer, which for ``mlp_pairwise`` is
    ``(B, B', width)``)."""
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(n_in, n_out))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


def _first_layer(layer: nn.Linear, *indices: torch.Tensor, columns: torch.Tensor | None = None) -> torch.Tensor:
    """``layer`` applied to concatenated one-hot inputs, given as the indices into ``layer``'s input (each part's
    offset already added): the sum of those columns of the weight, then the bias, ``(B, out)``. These are the values
    of ``layer(one_hot_concatenation)`` (the product's nonzero terms, summed in its order, then the bias); the
    gradient reaches only the columns used. ``columns``: ``layer.weight.t().contiguous()`` if the caller has it."""
    if columns is None:
        columns = layer.weight.t().contiguous()  # (in, out): column k of the weight as a contiguous row
    out = torch.index_select(columns, 0, indices[0])
    for index in indices[1:]:
        out = out.add_(torch.index_select(columns, 0, index))
    return out.add_(layer.bias)


def _rest(net: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``net[1:](x)``: the layers after the first, called in turn (the same modules and values, without building the
    ``nn.Sequential`` that slicing makes on every call)."""
    for layer in list(net._modules.values())[1:]:
        x = layer(x)
    return x


def _check_sizes(parametrisation: str, sizes: dict[str, Any], n_hidden: Any) -> None:
    if parametrisation not in PARAMETRISATIONS:
        raise ValueError(f"parametrisation must be one of {PARAMETRISATIONS}, got {parametrisation!r}")
    for name, value in sizes.items():
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if isinstance(n_hidden, bool) or not isinstance(n_hidden, (int, np.integer)) or n_hidden < 0:
        raise ValueError(f"n_hidden must be a non-negative integer, got {n_hidden!r}")
    if parametrisation == "mlp" and n_hidden < 1:
        raise ValueError("the mlp critic needs n_hidden >= 1 (without a hidden layer s, a and g cannot interact)")


class CriticBase(nn.Module):
    """Contrastive critic ``f(s, a, g)`` on one-hot inputs: the networks and inputs (the logits are the student's).

    Args:
        n_states: ``S`` (goals are states, so ``G = S``).
        n_actions: ``A``.
        parametrisation: ``"mlp"``, ``"inner_product"`` or ``"l2"``.
        repr_dim: ``d``, the dimension of ``phi(s, a)`` and ``psi(g)`` (unused by ``mlp``).
        hidden: width of the hidden layers.
        n_hidden: number of hidden layers of each network (``mlp``: the critic network, at least 1; otherwise ``phi``
            and ``psi`` each). ``0`` makes ``phi`` and ``psi`` linear in the one-hot input, i.e. embedding tables.

    Attributes: ``net`` (``mlp``: input ``S + A + S``, output 1), ``phi_net`` (input ``S + A``, output ``d``),
    ``psi_net`` (input ``S``, output ``d``), ``bias`` (``l2``: the scalar ``b``, a parameter initialised to 0).

    Inputs everywhere are int64 tensors of indices; ``states``, ``actions``, ``goals`` have shape ``(B,)``.
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        parametrisation: str = "mlp",
        repr_dim: int = 32,
        hidden: int = 128,
        n_hidden: int = 1,
    ) -> None:
        super().__init__()
        sizes = {"n_states": n_states, "n_actions": n_actions, "repr_dim": repr_dim, "hidden": hidden}
        _check_sizes(parametrisation, sizes, n_hidden)
        self.n_states, self.n_actions = int(n_states), int(n_actions)
        self.parametrisation = parametrisation
        self.repr_dim, self.hidden, self.n_hidden = int(repr_dim), int(hidden), int(n_hidden)
        S, A, d, h = self.n_states, self.n_actions, self.repr_dim, self.hidden
        if parametrisation == "mlp":
            self.net = mlp([S + A + S] + [h] * self.n_hidden + [1])
        else:
            self.phi_net = mlp([S + A] + [h] * self.n_hidden + [d])
            self.psi_net = mlp([S] + [h] * self.n_hidden + [d])
            if parametrisation == "l2":
                self.bias = nn.Parameter(torch.zeros(()))

    # -- inputs -----------------------------------------------------------------------------------------------------
    def _check_indices(self, x: Any, name: str, upper: int) -> torch.Tensor:
        if isinstance(x, np.ndarray):
            x = torch.from_numpy(x)
        if not isinstance(x, torch.Tensor) or x.dtype not in (torch.int64, torch.int32):
            raise TypeError(
                f"{name} must be an int64 tensor of indices, got {type(x).__name__} {getattr(x, 'dtype', '')}"
            )
        if x.ndim != 1:
            raise ValueError(f"{name} must have shape (B,), got {tuple(x.shape)}")
        if x.numel() and (int(x.min()) < 0 or int(x.max()) >= upper):
            raise ValueError(f"{name} must lie in [0, {upper}), got values in [{int(x.min())}, {int(x.max())}]")
        return x.long()

    def _check_pairs(self, states: Any, actions: Any) -> tuple[torch.Tensor, torch.Tensor]:
        states = self._check_indices(states, "states", self.n_states)
        actions = self._check_indices(actions, "actions", self.n_actions)
        if states.shape != actions.shape:
            raise ValueError(
                f"states and actions must have the same shape, got {tuple(states.shape)}, {tuple(actions.shape)}"
            )
        return states, actions

    def encode_state_action(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """One-hot input ``[onehot(s), onehot(a)]``, float ``(B, S + A)``."""
        states, actions = self._check_pairs(states, actions)
        return torch.cat([F.one_hot(states, self.n_states), F.one_hot(actions, self.n_actions)], dim=1).float()

    def encode_goal(self, goals: torch.Tensor) -> torch.Tensor:
        """One-hot input ``onehot(g)``, float ``(B, S)``."""
        goals = self._check_indices(goals, "goals", self.n_states)
        return F.one_hot(goals, self.n_states).float()

    # -- representations --------------------------------------------------------------------------------------------
    # The networks are defined on one-hot inputs (``net(encode_...(...))`` is the function), but they are evaluated by
    # lookups: a one-hot row times the first layer's weight is one column of that weight, so the first layer is a sum
    # of weight columns plus the bias (``_first_layer``), in the one-hot product's order of rounding (the same values)
    # and without the (B, S + A) matrix product. Where a batch has more rows than there are distinct inputs (a goal
    # batch of B > S rows, a pair batch of B > S A rows), each distinct input goes through the network once and the
    # rows are gathered from that table.
    def phi(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """State-action representation ``phi(s, a)``, ``(B, d)`` (``inner_product`` and ``l2`` only):
        ``phi_net([onehot(s), onehot(a)])``."""
        if self.parametrisation == "mlp":
            raise ValueError("the mlp critic has no representations phi, psi; use inner_product or l2")
        states, actions = self._check_pairs(states, actions)
        S, A = self.n_states, self.n_actions
        if states.numel() > S * A:
            every_state = torch.arange(S).repeat_interleave(A)
            table = _rest(self.phi_net, _first_layer(self.phi_net[0], every_state, S + torch.arange(A).repeat(S)))
            return torch.index_select(table, 0, states * A + actions)
        return _rest(self.phi_net, _first_layer(self.phi_net[0], states, S + actions))

    def psi(self, goals: torch.Tensor) -> torch.Tensor:
        """Goal representation ``psi(g)``, ``(B, d)`` (``inner_product`` and ``l2`` only): ``psi_net(onehot(g))``."""
        if self.parametrisation == "mlp":
            raise ValueError("the mlp critic has no representations phi, psi; use inner_product or l2")
        goals = self._check_indices(goals, "goals", self.n_states)
        if goals.numel() > self.n_states:
            table = _rest(self.psi_net, _first_layer(self.psi_net[0], torch.arange(self.n_states)))
            return torch.index_select(table, 0, goals)
        return _rest(self.psi_net, _first_layer(self.psi_net[0], goals))

    def mlp_logits(self, states: torch.Tensor, actions: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        """``mlp`` logits of aligned triples, ``(B,)``: ``net([onehot(s), onehot(a), onehot(g)])``."""
        x = torch.cat([self.encode_state_action(states, actions), self.encode_goal(goals)], dim=1)
        return self.net(x).squeeze(-1)

    def mlp_pairwise(self, states: torch.Tensor, actions: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        """``mlp`` logits for every pair, ``(B, B')``: ``out[i, j] = net([onehot(s_i), onehot(a_i), onehot(g_j)])``.

        The first layer is linear in the concatenated input, so ``W [x_sa; x_g] + b = (W_sa x_sa + b) + W_g x_g``:
        both halves are computed once per row (by lookups of weight columns) and added by broadcasting, instead of
        building ``B B'`` inputs.
        """
        states, actions = self._check_pairs(states, actions)
        goals = self._check_indices(goals, "goals", self.n_states)
        S, A = self.n_states, self.n_actions
        first = self.net[0]
        columns = first.weight.t().contiguous()  # (S + A + S, h), one copy for both halves
        h_sa = _first_layer(first, states, S + actions, columns=columns)  # (B, h): W_sa x_sa + b
        h_g = torch.index_select(columns, 0, S + A + goals)  # (B', h): W_g x_g
        return _rest(self.net, h_sa[:, None, :] + h_g[None, :, :]).squeeze(-1)

    @torch.no_grad()
    def logit_table(self) -> np.ndarray:
        """``f(s, a, g)`` for every triple as a float64 numpy array ``(S, A, S)`` (uses the student's ``pairwise``)."""
        S, A = self.n_states, self.n_actions
        states = torch.arange(S).repeat_interleave(A)
        actions = torch.arange(A).repeat(S)
        table = self.pairwise(states, actions, torch.arange(S))  # (S * A, S), rows in (s, a) order
        return table.double().cpu().numpy().reshape(S, A, S)

    def pairwise(self, states: torch.Tensor, actions: torch.Tensor, goals: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError("Critic.pairwise is the student's (critic.py)")
