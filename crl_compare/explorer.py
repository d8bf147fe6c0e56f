r"""The interactive explorer: one self-contained HTML page of a ``crl-compare`` run, for a lecture hall.

``write_explorer(tables_path, metrics_path, html_path)`` reads what ``crl-compare --out DIR`` writes (``tables.npz``,
``metrics.json``) and writes one HTML file that needs no network and no Python kernel. The page shows

* for a chosen start ``s`` and action ``a``: maps over all goals ``g`` of the exact ``log R[s, a, g]``, the learned
  ``f[s, a, g]`` and ``f - log R``, on the map with its walls, with one colour scale;
* for a chosen goal ``g``: the greedy arrows ``argmax_a f[s, a, g]`` and ``argmax_a log R[s, a, g]`` side by side,
  each over the exact probability that its own greedy policy reaches ``g`` within the horizon, disagreements marked;
* the scatter of ``f`` against ``log R`` over all ``(s, a, g)``;
* the metrics and the configuration of the run;
* with held-out goals (``crl-compare --held-out-goals K``: ``tables.npz`` holds ``held_out_goals``), those goals
  marked with a corner triangle on the maps over goals, and named in the policy heading when the chosen goal is one.

Everything exact (greedy actions, reach probabilities, the target policy's ratio) is computed here in Python with
``gridworlds.exact`` and embedded, so the JavaScript only displays numbers; the browser
tests compare what it shows with these tables.

For a temporal-difference run (Q7, ``crl-compare --method td``) ``tables.npz`` also holds ``target_policy``
``(S, G, A)`` and ``goal_distribution`` ``(S,)``; the logits then estimate ``log(M^{target_g}[s, a, g] / q[g])``. The
page then shows that ratio (recomputed here from ``P``, ``target_policy`` and ``goal_distribution``) as the exact
reference, and offers the Monte Carlo critic (``mc_logits``) and the data policy's ratio (``mc_log_ratio``) as well
when the file holds them.

A run on sampled goals (``crl-compare --goals K``, and every map above the dense limit such as ``large_maze``) has
``(S, A, K)`` columns, ``goals`` and a sparse ``P`` (``P_data``, ``P_indices``, ``P_indptr``, ``P_shape``) in its
``tables.npz``: the page then shows ``PAGE_GOALS`` of those goals, evenly spaced in their list (the maps over goals
colour only them, ringed on a large map; only they can be chosen as ``g``), with greedy actions and reach
probabilities from ``gridworlds.exact``'s sparse solves, and the scatter over their columns.

Why no plotting library: the views are a few hundred coloured squares, arrows and one scatter of at most ~10^5
points; plain SVG and one canvas do that in about 450 lines of script, keep the file small, and leave nothing to
license or pin.
"""

from __future__ import annotations

import argparse
import base64
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse

import gridworlds
from gridworlds import exact

ASSETS = Path(__file__).with_name("explorer_assets")
#: Keys ``tables.npz`` must hold for the page (the rest are optional).
REQUIRED_KEYS = ("logits", "log_ratio", "P", "gamma")
#: Goal-reaching horizon when ``metrics.json`` does not name one (crl-compare's default).
DEFAULT_HORIZON = 100
#: Keys of a run on sampled goals (``crl_compare.large_map``), in place of ``P``.
SAMPLED_KEYS = ("logits", "log_ratio", "goals", "P_data", "P_indices", "P_indptr", "P_shape", "gamma", "cells", "walls")
#: Goals a page of a sampled-goal run shows: the page embeds ``(S, A, K)`` float32 tables, 4 MB each at ``S = 10^4``,
#: ``K = 20``, and draws each map with ``S`` cells.
PAGE_GOALS = 20


# -- loading and validation -----------------------------------------------------------------------------------------
def load_tables(tables_path: Path) -> dict[str, np.ndarray]:
    """The arrays of a ``tables.npz``, checked: ``logits`` and ``log_ratio`` ``(S, A, S)`` like ``P``."""
    tables_path = Path(tables_path)
    if not tables_path.is_file():
        raise FileNotFoundError(f"tables file not found: {tables_path} (crl-compare --out DIR writes DIR/tables.npz)")
    with np.load(tables_path) as npz:
        tables = {key: npz[key] for key in npz.files}
    if "goals" in tables:
        return _check_sampled(tables, tables_path)
    missing = [key for key in REQUIRED_KEYS if key not in tables]
    if missing:
        raise ValueError(
            f"{tables_path} lacks {missing}; expected at least {list(REQUIRED_KEYS)}, got {sorted(tables)}"
        )
    P = exact.check_transitions(tables["P"])
    for key in ("logits", "log_ratio"):
        if tables[key].shape != P.shape:
            raise ValueError(f"{key} must have the shape (S, A, S) = {P.shape} of P, got {tables[key].shape}")
    if not np.isfinite(tables["logits"]).all():
        raise ValueError("logits must be finite everywhere (the learned critic's table)")
    if "target_policy" in tables:
        S, A, _ = P.shape
        if tables["target_policy"].shape != (S, S, A):
            got = tables["target_policy"].shape
            raise ValueError(f"target_policy must have shape (S, G, A) = {(S, S, A)}, got {got}")
        if "goal_distribution" not in tables:
            raise ValueError("tables.npz has target_policy but no goal_distribution (the negatives' q, shape (S,))")
        exact.check_distribution(tables["goal_distribution"], (S,), "goal_distribution")
    return tables


def sparse_transitions(tables: dict[str, np.ndarray]) -> scipy.sparse.csr_array:
    """The ``(S * A, S)`` transition rows of a sampled-goal run's ``tables.npz`` (row ``s * A + a`` is ``P[s, a]``)."""
    shape = tuple(int(n) for n in tables["P_shape"])
    return scipy.sparse.csr_array((tables["P_data"], tables["P_indices"], tables["P_indptr"]), shape=shape)


def _check_sampled(tables: dict[str, np.ndarray], tables_path: Path) -> dict[str, np.ndarray]:
    missing = [key for key in SAMPLED_KEYS if key not in tables]
    if missing:
        raise ValueError(f"{tables_path} holds goals but lacks {missing} (a crl-compare --goals K run writes them)")
    _, S, A = exact.check_sparse_transitions(sparse_transitions(tables))
    goals = np.asarray(tables["goals"])
    if goals.ndim != 1 or not goals.size or not np.issubdtype(goals.dtype, np.integer):
        raise ValueError(f"goals must be a non-empty 1-D integer array, got {goals.dtype} of shape {goals.shape}")
    if goals.min() < 0 or goals.max() >= S or len(np.unique(goals)) != goals.size:
        raise ValueError(f"goals must be distinct states in [0, {S}), got {goals.tolist()[:10]}")
    for key in ("logits", "log_ratio"):
        if tables[key].shape != (S, A, goals.size):
            raise ValueError(f"{key} must have the shape (S, A, K) = {(S, A, goals.size)}, got {tables[key].shape}")
    if not np.isfinite(tables["logits"]).all():
        raise ValueError("logits must be finite everywhere (the learned critic's table)")
    return tables


def load_metrics(metrics_path: Path | None) -> dict[str, Any]:
    """``metrics.json`` as a dict (``{}`` when no path is given)."""
    if metrics_path is None:
        return {}
    metrics_path = Path(metrics_path)
    if not metrics_path.is_file():
        raise FileNotFoundError(f"metrics file not found: {metrics_path}")
    metrics = json.loads(metrics_path.read_text())
    if not isinstance(metrics, dict):
        raise ValueError(f"{metrics_path} must hold a JSON object, got {type(metrics).__name__}")
    return metrics


def _n_states(tables: dict[str, np.ndarray]) -> int:
    """``S``, from the dense ``P`` or, for a run on sampled goals, the sparse rows' shape ``(S * A, S)``."""
    return int(tables["P"].shape[0]) if "P" in tables else int(tables["P_shape"][1])


def _horizon(metrics: dict[str, Any]) -> int:
    return int(metrics.get("config", {}).get("horizon", DEFAULT_HORIZON))


def grid_layout(tables: dict[str, np.ndarray], metrics: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """The wall mask ``(H, W)`` and the cell of each state ``(S, 2)``.

    Taken from ``tables["walls"]`` (and ``tables["cells"]``) when present; otherwise rebuilt from the layout named in
    ``metrics["config"]`` with ``gridworlds.make`` and checked against ``P`` (a map whose dynamics differ is refused,
    since the arrows would then be drawn on the wrong cells).
    """
    S = _n_states(tables)
    if "walls" in tables:
        walls = tables["walls"].astype(bool)
        # States are the free cells numbered row by row (gridworlds.GridWorldEnv), so walls alone give the cells.
        cells = tables["cells"].astype(np.int64) if "cells" in tables else np.argwhere(~walls)
    else:
        config = metrics.get("config", {})
        layout = config.get("layout")
        if layout is None:
            raise ValueError(
                "cannot draw the map: tables.npz has no 'walls' and metrics.json has no config.layout; "
                "pass the metrics.json of the run"
            )
        env = gridworlds.make(layout, slip=float(config.get("slip", 0.0)))
        if env.P.shape != tables["P"].shape or not np.allclose(env.P, tables["P"]):
            raise ValueError(
                f"the layout {layout!r} named in metrics.json does not match tables.npz: its P has shape "
                f"{env.P.shape} (or other dynamics) against {tables['P'].shape}"
            )
        walls, cells = env.walls, env.cells
    inside = walls.ndim == 2 and cells.shape == (S, 2) and (cells >= 0).all() and (cells < walls.shape).all()
    if not inside or walls[cells[:, 0], cells[:, 1]].any():
        raise ValueError(f"cells must be (S, 2) = ({S}, 2) free cells of the (H, W) wall map, got {cells.shape}")
    return walls, cells


# -- the exact side ---------------------------------------------------------------------------------------------------
def _policy_view(P: np.ndarray, values: np.ndarray, horizon: int) -> dict[str, np.ndarray]:
    """Greedy actions ``(S, G)`` of a value table ``(S, A, G)`` and the exact probability they reach each goal."""
    greedy = exact.greedy_actions(values)
    return {"greedy": greedy, "reach": exact.reach_probability(P, greedy, horizon)}


def equivalent_actions(P: Any) -> tuple[np.ndarray, np.ndarray]:
    """``equiv[s, a]``: the lowest action whose transition row equals ``a``'s (within 1e-12); ``stays[s, a]``: ``a``
    cannot move (``P[s, a, s] = 1`` within 1e-12). Both ``(S, A)``.

    ``P`` is the dense ``(S, A, S)`` table or the ``(S * A, S)`` sparse rows of a large map
    (``gridworlds.exact.check_sparse_transitions`` takes either). Two actions with identical ``P[s, a]`` (e.g. up into
    a wall and stay) have identical exact ratios, so a greedy tie between them is no disagreement; the page draws a
    non-moving action as a dot, not as an arrow into a wall.
    """
    P_rows, S, A = exact.check_sparse_transitions(P)
    rows = [P_rows[np.arange(S) * A + a] for a in range(A)]  # (S, S) each: action a's row of every state
    equiv = np.tile(np.arange(A), (S, 1))
    for a in range(A):  # A^2 / 2 sparse row differences, each over all states at once
        for b in range(a):
            same = np.asarray(abs(rows[a] - rows[b]).max(axis=1).todense()).ravel() <= 1e-12
            equiv[:, a] = np.where(same & (equiv[:, a] == a), b, equiv[:, a])
    stays = np.abs(P_rows[np.arange(S * A), np.repeat(np.arange(S), A)] - 1.0).reshape(S, A) <= 1e-12
    return equiv, stays


def tables_to_show(tables: dict[str, np.ndarray]) -> tuple[list[dict], list[dict]]:
    """The learned tables and the exact references the page offers, each ``{"key", "label", "table", "note"}``.

    A Monte Carlo run: the critic's ``logits`` against the data policy's ``log_ratio``. A TD run (``target_policy``
    present): the TD critic's ``logits`` and, when saved, the Monte Carlo critic's ``mc_logits`` on the same data;
    against the target policy's ratio (recomputed here from ``P``, ``target_policy`` and ``goal_distribution``) and,
    when saved, the data policy's ``mc_log_ratio``. The first of each list is shown first.
    """
    P, gamma = tables["P"].astype(np.float64), float(tables["gamma"])
    if "target_policy" not in tables:
        learned = [{"key": "critic", "label": "critic", "table": tables["logits"], "note": "the learned logits f"}]
        data_note = "log R = log(M / m) of the data policy: what a Monte Carlo critic estimates"
        refs = [{"key": "data", "label": "data policy", "table": tables["log_ratio"], "note": data_note}]
        return learned, refs
    learned = [{"key": "td", "label": "TD critic", "table": tables["logits"], "note": "the TD critic's logits"}]
    if "mc_logits" in tables:
        mc_note = "the Monte Carlo critic's logits on the same data"
        learned.append({"key": "mc", "label": "MC critic", "table": tables["mc_logits"], "note": mc_note})
    log_target = exact.target_log_ratio(P, tables["target_policy"], tables["goal_distribution"], gamma)
    target_note = "log(M^target_g / q): the target policy's ratio, what a TD critic estimates"
    refs = [{"key": "target", "label": "target policy", "table": log_target, "note": target_note}]
    if "mc_log_ratio" in tables:
        data_note = "log(M / m) of the data policy: what a Monte Carlo critic estimates"
        refs.append({"key": "data", "label": "data policy", "table": tables["mc_log_ratio"], "note": data_note})
    return learned, refs


def build_payload(tables: dict[str, np.ndarray], metrics: dict[str, Any]) -> dict[str, Any]:
    """Everything the page shows, as JSON-ready data (big tables base64-encoded little-endian).

    Per learned table and per exact reference: the table ``(S, A, G)`` as float32, its greedy actions ``(S, G)``
    and the exact probability ``(S, G)`` that those actions reach each goal within the run's horizon.
    """
    if "goals" in tables:
        return _sampled_payload(tables, metrics)
    P = tables["P"].astype(np.float64)
    horizon = _horizon(metrics)
    learned, references = tables_to_show(tables)
    values = [np.asarray(v["table"], dtype=np.float64) for v in learned + references]
    for v, table in zip(learned + references, values, strict=True):
        if table.shape != P.shape or np.isnan(table).any():
            raise ValueError(f"{v['key']} table must be (S, A, S) = {P.shape} without NaN, got {table.shape}")
    equiv, stays = equivalent_actions(P)

    def encoded(view: dict, table: np.ndarray) -> dict[str, Any]:
        policy = _policy_view(P, table, horizon)
        return _view(view["key"], view["label"], view["note"], table, policy["greedy"], policy["reach"])

    return _page(
        tables,
        metrics,
        equiv=equiv,
        stays=stays,
        learned=[encoded(v, t) for v, t in zip(learned, values[: len(learned)], strict=True)],
        references=[encoded(v, t) for v, t in zip(references, values[len(learned) :], strict=True)],
        finite=[v[np.isfinite(v)] for v in values],
        goals=None,  # every state is a goal column
    )


def _view(key: str, label: str, note: str, table: np.ndarray, greedy: np.ndarray, reach: np.ndarray) -> dict:
    """One table the page offers: ``(S, A, G)`` float32, its greedy actions and their reach ``(S, G)``, base64."""
    return {"key": key, "label": label, "note": note, "table": _b64(table, np.float32),
            "greedy": _b64(greedy, np.uint8), "reach": _b64(reach, np.float32)}  # fmt: skip


def _page(
    tables: dict[str, np.ndarray],
    metrics: dict[str, Any],
    *,
    equiv: np.ndarray,
    stays: np.ndarray,
    learned: list[dict],
    references: list[dict],
    finite: list[np.ndarray],
    goals: list[int] | None,
) -> dict[str, Any]:
    """The payload around the encoded views: the map, the colour range over the ``finite`` values, the actions'
    equivalence ``(S, A)``, the held-out goals, the goal columns (``None``: every state), the metrics and config."""
    S, A = equiv.shape
    walls, cells = grid_layout(tables, metrics)
    config = metrics.get("config", {})
    return {
        "n_states": S,
        "n_actions": A,
        "height": int(walls.shape[0]),
        "width": int(walls.shape[1]),
        "cells": cells.tolist(),
        "action_names": list(gridworlds.ACTION_NAMES[:A]),
        "gamma": float(tables["gamma"]),
        "horizon": _horizon(metrics),
        "colour_range": _colour_range(np.concatenate(finite)),
        "equiv": _b64(equiv, np.uint8),
        "stays": _b64(stays, np.uint8),
        "learned": learned,
        "references": references,
        "held_out_goals": held_out_goals(tables),
        "observation": str(tables.get("observation", "onehot")),
        "goals": goals,
        "metrics": _json_safe(_page_metrics(metrics)),
        "config": _json_safe(config),
    }


def _sampled_payload(tables: dict[str, np.ndarray], metrics: dict[str, Any]) -> dict[str, Any]:
    """``build_payload`` for a run on sampled goals: ``PAGE_GOALS`` of its goal columns, ``(S, A, K)``, and the
    greedy actions and reach probabilities ``(S, K)`` of each table from the sparse solves."""
    P_rows, S, A = exact.check_sparse_transitions(sparse_transitions(tables))
    sampled = np.asarray(tables["goals"], dtype=np.int64)
    # PAGE_GOALS of them, evenly spaced in the run's list (which large_map sorts by state: spread over the map)
    shown = np.unique(np.linspace(0, sampled.size - 1, min(sampled.size, PAGE_GOALS)).round().astype(np.int64))
    goals = sampled[shown]
    horizon = _horizon(metrics)
    views = [
        ("critic", "critic", tables["logits"], "the learned logits f on the sampled goals"),
        ("data", "data policy", tables["log_ratio"], "log R = log(M / m) of the data policy on the sampled goals"),
    ]
    encoded, finite = [], []
    for key, label, table, note in views:
        table = np.asarray(table, dtype=np.float64)[:, :, shown]
        finite.append(table[np.isfinite(table)])
        greedy = exact.greedy_actions(table)
        reach = exact.sparse_reach_probability(P_rows, greedy, horizon, goals)
        encoded.append(_view(key, label, note, table, greedy, reach))
    equiv, stays = equivalent_actions(P_rows)
    return _page(
        tables,
        metrics,
        equiv=equiv,
        stays=stays,
        learned=encoded[:1],
        references=encoded[1:],
        finite=finite,
        goals=goals.tolist(),
    )


def held_out_goals(tables: dict[str, np.ndarray]) -> list[int]:
    """The held-out goal states of a run (``tables["held_out_goals"]``; none when absent), checked."""
    S = _n_states(tables)
    goals = np.asarray(tables.get("held_out_goals", np.zeros(0, dtype=np.int64))).reshape(-1)
    if goals.size and (not np.issubdtype(goals.dtype, np.integer) or goals.min() < 0 or goals.max() >= S):
        raise ValueError(f"held_out_goals must be states in [0, {S}), got {goals.tolist()}")
    return [int(g) for g in goals]


def _page_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    """The metrics the summary lists: all but the configuration and the list of sampled goals (the page names the
    ones it shows); of the seen and held-out blocks only Pearson, excess loss and greedy reach (the page must fit one
    screen)."""
    keep = ("n_goals", "pearson", "excess_loss", "reach_rate_learned")
    out = {}
    for key, value in metrics.items():
        if key in ("config", "goals"):
            continue
        out[key] = {k: v for k, v in value.items() if k in keep} if key in ("seen", "held_out") else value
    return out


def _colour_range(values: np.ndarray) -> list[float]:
    """``[low, high]`` of the shared colour scale: the 0.5% and 99.5% quantiles, widened to contain 0.

    White is 0 and the two halves are scaled separately, because ``log R`` runs from about -10 (far goals) to about
    +3 (the next cell); beyond the quantiles the colours saturate rather than let one outlier wash out the maps.
    """
    low, high = np.percentile(values, [0.5, 99.5])
    return [float(min(low, -1e-3)), float(max(high, 1e-3))]


def _json_safe(value: Any) -> Any:
    """``value`` with non-finite floats replaced by their names (JSON has no NaN or infinity)."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    return value


def _b64(array: np.ndarray, dtype: type) -> str:
    """C-order little-endian bytes of ``array`` as ``dtype``, base64: a third of the size of JSON numbers."""
    return base64.b64encode(np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()).decode()


# -- the page ---------------------------------------------------------------------------------------------------------
def render_html(payload: dict[str, Any]) -> str:
    """The page: the template with its style, script and the data inlined (nothing is fetched at view time)."""
    template = (ASSETS / "explorer.html").read_text()
    data = json.dumps(payload, separators=(",", ":"), allow_nan=False)
    # Inside <script> only "</" could end the element early; JSON allows the escaped form "<\/".
    data = data.replace("</", "<\\/")
    title = "crl explorer"
    if payload["config"].get("layout"):
        title += f": {payload['config']['layout']}"
    return (
        template.replace("{{TITLE}}", title)
        .replace("{{STYLE}}", (ASSETS / "explorer.css").read_text())
        .replace("{{SCRIPT}}", (ASSETS / "explorer.js").read_text())
        .replace("{{DATA}}", data)
    )


def write_explorer(tables_path: Path, metrics_path: Path | None, html_path: Path) -> Path:
    """Write the explorer page of a run to ``html_path`` (parent created) and return the path.

    ``tables_path``: a ``tables.npz`` from ``crl-compare --out DIR``; ``metrics_path``: its ``metrics.json`` (or
    ``None``: then ``tables.npz`` must hold ``walls`` and ``cells`` and the summary is empty).
    """
    tables = load_tables(Path(tables_path))
    metrics = load_metrics(metrics_path)
    html = render_html(build_payload(tables, metrics))
    html_path = Path(html_path)
    html_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = html_path.with_name(html_path.name + ".tmp")
    tmp.write_text(html, encoding="utf-8")
    tmp.replace(html_path)
    return html_path


def main(argv: list[str] | None = None) -> int:
    """``crl-explore DIR``: build ``DIR/explorer.html`` from ``DIR/tables.npz`` and ``DIR/metrics.json``."""
    p = argparse.ArgumentParser(
        prog="crl-explore",
        description="Build the interactive explorer page (one self-contained HTML file) from a crl-compare output.",
    )
    p.add_argument("dir", type=Path, nargs="?", default=None, help="a crl-compare --out directory")
    p.add_argument("--tables", type=Path, default=None, help="tables.npz (default DIR/tables.npz)")
    p.add_argument("--metrics", type=Path, default=None, help="metrics.json (default DIR/metrics.json if it exists)")
    p.add_argument("--html", type=Path, default=None, help="output page (default DIR/explorer.html)")
    args = p.parse_args(argv)
    if args.dir is None and (args.tables is None or args.html is None):
        p.error("give a crl-compare output directory, or both --tables and --html")
    tables = args.tables or args.dir / "tables.npz"
    metrics = args.metrics
    if metrics is None and args.dir is not None and (args.dir / "metrics.json").is_file():
        metrics = args.dir / "metrics.json"
    html = args.html or args.dir / "explorer.html"
    try:
        path = write_explorer(tables, metrics, html)
    except (OSError, ValueError) as err:
        print(f"crl-explore: {type(err).__name__}: {err}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB); open it in any browser, no network needed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
