"""The HTML explorer (``crl_compare.explorer``), loaded in headless Chromium: what the page shows is checked against
``tables.npz`` and against greedy policies and reach probabilities computed here, independently of the package.

The tables are synthetic but consistent: the exact ratio of a real map (``maze``: walls, dead ends, 50 states) from
an exact occupancy, and "learned" logits that are the exact ratio plus seeded noise, so the learned and exact greedy
policies disagree in places. A TD run adds a target policy and recomputes its ratio here by one linear solve per goal.

Without Chromium, chromedriver or selenium the browser tests skip with the reason; with ``CRL_REQUIRE_BROWSER=1``
(set by ``.ci/run``) they fail instead. ``CRL_EXPLORER_SCREENSHOTS=DIR`` also saves the screenshots in ``DIR``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

import gridworlds
from crl_compare import explorer
from gridworlds import exact

ROOT = Path(__file__).resolve().parents[2]
FOUR_ROOMS_RUN = ROOT / "benchmarks" / "results" / "compare"
GAMMA, HORIZON, TIE = 0.9, 30, exact.TIE_TOLERANCE


# -- synthetic runs and the independent truth -----------------------------------------------------------------------
def _metrics(layout: str, **extra) -> dict:
    config = {"layout": layout, "gamma": GAMMA, "slip": 0.0, "horizon": HORIZON, "seed": 0, "state": None,
              "action": 4, "goal": None, "impl": "synthetic"}  # fmt: skip
    return {"pearson": 0.9, "excess_loss": 0.05, "reach_rate_learned": 0.8, **extra, "config": config}


def _target_log_ratio(P: np.ndarray, target: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``log(M^{pi_g}[s, a, g] / q[g])`` by one dense solve per goal (not the package's batched code), with
    ``gridworlds.exact``'s 0/0 rule: ``-inf`` where the occupancy is 0."""
    S = P.shape[0]
    out = np.empty(P.shape)
    for g in range(S):
        P_g = np.einsum("sa,sax->sx", target[:, g], P)
        V = (1 - GAMMA) * np.linalg.solve(np.eye(S) - GAMMA * P_g, P_g[:, g])
        M_g = np.maximum((1 - GAMMA) * P[:, :, g] + GAMMA * P @ V, 0.0)
        with np.errstate(divide="ignore"):
            out[:, :, g] = np.where(M_g > 0, np.log(M_g) - np.log(q[g]), -np.inf)
    return out


def greedy(values: np.ndarray) -> np.ndarray:
    """``(S, G)``: the lowest action within ``TIE`` of the best (the package's documented tie rule)."""
    return np.argmax(values >= values.max(axis=1, keepdims=True) - TIE, axis=1)


def reach(P: np.ndarray, actions: np.ndarray, g: int) -> np.ndarray:
    """``(S,)``: probability of arriving at ``g`` within ``HORIZON`` steps when each start follows ``actions[:, g]``."""
    S = P.shape[0]
    P_pi = P[np.arange(S), actions[:, g]]  # (S, S)
    arrive = P_pi[:, g].copy()
    P_pi[:, g] = 0.0
    h = np.zeros(S)
    for _ in range(HORIZON):
        h = arrive + P_pi @ h
    return h


def _uniform_policy_ratio(env, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """``(pi, M, p_sa, log_R)`` of the uniform policy on ``env``: its exact occupancy, a Dirichlet(5) pair
    distribution drawn from ``rng`` and the exact log ratio against that distribution's marginal."""
    S, A = env.n_states, env.n_actions
    pi = np.full((S, A), 1.0 / A)
    M = exact.discounted_occupancy(env.P, pi, GAMMA)
    p_sa = rng.dirichlet(np.full(S * A, 5.0)).reshape(S, A)
    return pi, M, p_sa, np.log(M) - np.log(np.einsum("sa,sax->x", p_sa, M))


def write_run(out: Path, layout: str = "maze", td: bool = False, seed: int = 0, held_out: tuple = ()) -> Path:
    env = gridworlds.make(layout)
    P, S, A = env.P, env.n_states, env.n_actions
    rng = np.random.default_rng(seed)
    pi, M, p_sa, log_R = _uniform_policy_ratio(env, rng)
    tables = {"P": P, "pi": pi, "gamma": np.float64(GAMMA), "p_sa": p_sa, "M": M, "cells": env.cells}
    if td:
        target = np.eye(A)[exact.optimal_goal_policy(P, GAMMA)]  # (S, G, A), greedy target
        q = rng.dirichlet(np.full(S, 5.0))
        log_target = _target_log_ratio(P, target, q)
        noise = rng.normal(0, 0.4, (2, *P.shape))
        tables.update(logits=log_target + noise[0], log_ratio=log_target, target_policy=target, goal_distribution=q)
        tables.update(mc_logits=log_R + noise[1], mc_log_ratio=log_R)
    else:
        tables.update(logits=log_R + rng.normal(0, 0.4, P.shape), log_ratio=log_R)
    extra = {"method": "td"} if td else {}
    if held_out:  # a run of crl-compare --held-out-goals: the marks and the split metrics
        tables.update(held_out_goals=np.asarray(held_out, dtype=np.int64), observation=np.str_("coords"))
        block = {"n_goals": 0, "pearson": 0.9, "spearman": 0.9, "excess_loss": 0.1, "reach_rate_learned": 0.7,
                 "reach_rate_exact_ratio": 1.0, "reach_rate_optimal": 1.0}  # fmt: skip
        extra.update(seen={**block, "n_goals": S - len(held_out)}, held_out={**block, "n_goals": len(held_out)})
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "tables.npz", **tables)
    (out / "metrics.json").write_text(json.dumps(_metrics(layout, **extra)))
    return explorer.write_explorer(out / "tables.npz", out / "metrics.json", out / "explorer.html")


def write_sampled_run(out: Path, goals: tuple[int, ...], layout: str = "maze", seed: int = 2) -> tuple[Path, dict]:
    """A run on sampled goals as ``crl_compare.large_map`` writes it (``(S, A, K)`` columns, a sparse ``P``), on a map
    small enough for the dense truth; returns the page and the dense tables (every goal) it was cut from."""
    env = gridworlds.make(layout, slip=0.1)
    P = env.P
    rng = np.random.default_rng(seed)
    *_, log_R = _uniform_policy_ratio(env, rng)
    dense = {"P": P, "log_ratio": log_R, "logits": log_R + rng.normal(0, 0.4, P.shape)}
    cols = np.asarray(goals, dtype=np.int64)
    rows = env.P_sparse
    tables = {"goals": cols, "logits": dense["logits"][:, :, cols], "log_ratio": log_R[:, :, cols], "P_data": rows.data,
              "P_indices": rows.indices, "P_indptr": rows.indptr, "P_shape": np.asarray(rows.shape, dtype=np.int64),
              "gamma": np.float64(GAMMA), "cells": env.cells, "walls": env.walls}  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / "tables.npz", **tables)
    (out / "metrics.json").write_text(json.dumps(_metrics(layout, n_goals=len(goals), goals=list(goals))))
    return explorer.write_explorer(out / "tables.npz", out / "metrics.json", out / "explorer.html"), dense


@pytest.fixture(scope="module")
def mc_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("explorer_mc")
    write_run(out)
    return out, dict(np.load(out / "tables.npz"))


@pytest.fixture(scope="module")
def td_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("explorer_td")
    write_run(out, td=True, seed=1)
    return out, dict(np.load(out / "tables.npz"))


# -- without a browser ------------------------------------------------------------------------------------------------
def test_four_rooms_page_is_small_and_fetches_nothing(tmp_path):
    if not (FOUR_ROOMS_RUN / "tables.npz").is_file():
        pytest.skip(f"no four_rooms run at {FOUR_ROOMS_RUN}")
    page = explorer.write_explorer(FOUR_ROOMS_RUN / "tables.npz", FOUR_ROOMS_RUN / "metrics.json", tmp_path / "x.html")
    html = page.read_text()
    assert page.stat().st_size < 5e6, page.stat().st_size
    assert "Content-Security-Policy" in html and "default-src 'none'" in html
    # Nothing that could load a resource: no src/href to a URL, no CSS url()/@import, no fetch or XHR.
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", html)
    for needle in ("url(", "@import", "fetch(", "XMLHttpRequest", "<iframe", "<img"):
        assert needle not in html, needle


def test_bad_inputs_name_what_is_wrong(tmp_path, mc_run):
    out, tables = mc_run
    broken = {k: v for k, v in tables.items() if k != "log_ratio"}
    np.savez(tmp_path / "t.npz", **broken)
    with pytest.raises(ValueError, match="lacks \\['log_ratio'\\]"):
        explorer.write_explorer(tmp_path / "t.npz", out / "metrics.json", tmp_path / "x.html")
    np.savez(tmp_path / "t.npz", **{**tables, "logits": tables["logits"][:, :4]})
    with pytest.raises(ValueError, match="logits must have the shape"):
        explorer.write_explorer(tmp_path / "t.npz", out / "metrics.json", tmp_path / "x.html")
    (tmp_path / "m.json").write_text(json.dumps(_metrics("four_rooms")))
    with pytest.raises(ValueError, match="does not match tables.npz"):
        explorer.write_explorer(out / "tables.npz", tmp_path / "m.json", tmp_path / "x.html")
    with pytest.raises(FileNotFoundError, match="tables file not found"):
        explorer.write_explorer(tmp_path / "nothing.npz", None, tmp_path / "x.html")


def test_map_comes_from_the_walls_key_when_saved(tmp_path, mc_run):
    _, tables = mc_run
    env = gridworlds.make("maze")
    np.savez(tmp_path / "t.npz", **tables, walls=env.walls)  # as crl-compare saves it: no metrics needed
    payload = explorer.build_payload(explorer.load_tables(tmp_path / "t.npz"), {})
    assert (payload["height"], payload["width"]) == env.walls.shape and payload["cells"] == env.cells.tolist()
    walls = env.walls.copy()
    walls[tuple(env.cells[3])] = True  # a state drawn on a wall
    np.savez(tmp_path / "t.npz", **tables, walls=walls)
    with pytest.raises(ValueError, match="free cells of the"):
        explorer.write_explorer(tmp_path / "t.npz", None, tmp_path / "x.html")


def test_sampled_goal_pages_use_the_sparse_rows_and_show_at_most_page_goals(tmp_path):
    env = gridworlds.make("maze", slip=0.1)
    P, S, A = env.P, env.n_states, env.n_actions
    # the definition, pair by pair: the lowest action with the same row; a row that stays put
    want_equiv = np.array([[min(b for b in range(A) if np.abs(P[s, a] - P[s, b]).max() <= 1e-12) for a in range(A)]
                           for s in range(S)])  # fmt: skip
    want_stays = np.array([[abs(P[s, a, s] - 1.0) <= 1e-12 for a in range(A)] for s in range(S)])
    for given in (P, env.P_sparse):  # the dense table and the sparse rows of a large map
        equiv, stays = explorer.equivalent_actions(given)
        np.testing.assert_array_equal(equiv, want_equiv)
        np.testing.assert_array_equal(stays, want_stays)
    assert want_stays.any() and (want_equiv != np.arange(A)).any()  # walls make both cases occur
    goals = tuple(range(3, 3 + explorer.PAGE_GOALS + 5))
    write_sampled_run(tmp_path, goals)
    payload = explorer.build_payload(explorer.load_tables(tmp_path / "tables.npz"), {})
    spaced = [goals[round(k * (len(goals) - 1) / (explorer.PAGE_GOALS - 1))] for k in range(explorer.PAGE_GOALS)]
    assert payload["goals"] == spaced and spaced[0] == goals[0] and spaced[-1] == goals[-1]
    with np.load(tmp_path / "tables.npz") as npz:
        bad = dict(npz)
    bad["logits"] = bad["logits"][:, :, :-1]
    np.savez(tmp_path / "bad.npz", **bad)
    with pytest.raises(ValueError, match=r"logits must have the shape \(S, A, K\)"):
        explorer.load_tables(tmp_path / "bad.npz")


def test_command_line_builds_the_page(mc_run, capsys):
    out, _ = mc_run
    assert explorer.main([str(out), "--html", str(out / "cli.html")]) == 0
    assert (out / "cli.html").stat().st_size > 0 and "wrote" in capsys.readouterr().out


# -- in headless Chromium ---------------------------------------------------------------------------------------------
def _unavailable(reason: str):
    if os.environ.get("CRL_REQUIRE_BROWSER") == "1":
        pytest.fail(f"CRL_REQUIRE_BROWSER=1 but {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def browser():
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        _unavailable("selenium is not installed (pip install selenium)")
    binary = shutil.which("chromium") or shutil.which("chromium-browser")
    driver_path = shutil.which("chromedriver")
    if binary is None or driver_path is None:
        _unavailable("no chromium/chromedriver on PATH (Debian: apt-get install chromium chromium-driver)")
    options = webdriver.ChromeOptions()
    options.binary_location = binary
    profile = tempfile.mkdtemp(prefix="crl-chromium-")
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-dev-shm-usage", f"--user-data-dir={profile}"):  # fmt: skip
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    driver = webdriver.Chrome(service=Service(driver_path), options=options)
    driver.execute_cdp_cmd(
        "Emulation.setDeviceMetricsOverride", {"width": 1280, "height": 800, "deviceScaleFactor": 1, "mobile": False}
    )
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def open_page(driver, page: Path) -> float:
    """Load ``page`` from a file and return the seconds until the script has drawn everything."""
    driver.get("about:blank")  # leave the start page (Chromium's new-tab page loads its own chrome:// modules)
    driver.get_log("browser"), driver.get_log("performance")  # drop what earlier pages left
    start = time.perf_counter()
    driver.get(page.resolve().as_uri())
    for _ in range(200):
        if driver.execute_script("return !!(window.crlExplorer && window.crlExplorer.ready)"):
            return time.perf_counter() - start
        time.sleep(0.05)
    raise AssertionError(f"the page never became ready; console: {driver.get_log('browser')}")


def console_errors(driver) -> list:
    return [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]


def requested_urls(driver) -> list[str]:
    events = (json.loads(e["message"])["message"] for e in driver.get_log("performance"))
    return [e["params"]["request"]["url"] for e in events if e["method"] == "Network.requestWillBeSent"]


def attributes(driver, selector: str, *names: str) -> list[list[str]]:
    script = "return [...document.querySelectorAll(arguments[0])].map(e => arguments[1].map(n => e.getAttribute(n)))"
    return driver.execute_script(script, selector, list(names))


def shown_map(driver, map_id: str, S: int) -> np.ndarray:
    """The value each cell of a map shows (its ``data-value``, also the text of its tooltip), indexed by state."""
    values = np.full(S, np.nan)
    for state, value in attributes(driver, f"#{map_id} rect.cell", "data-state", "data-value"):
        values[int(state)] = float(value)
    return values


def shown_arrows(driver, map_id: str, S: int) -> np.ndarray:
    actions = np.full(S, -1)
    for state, action in attributes(driver, f"#{map_id} [data-action]", "data-state", "data-action"):
        actions[int(state)] = int(action)
    return actions


def save_screenshot(driver, tmp_path: Path, name: str) -> Path:
    path = tmp_path / name
    assert driver.save_screenshot(str(path)), "screenshot failed"
    extra = os.environ.get("CRL_EXPLORER_SCREENSHOTS")
    if extra:
        Path(extra).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(extra) / name)
    return path


@pytest.mark.slow  # drives headless Chromium
def test_loads_without_errors_or_network_and_fits_the_projector(browser, mc_run, tmp_path):
    out, _ = mc_run
    seconds = open_page(browser, out / "explorer.html")
    assert console_errors(browser) == []
    urls = requested_urls(browser)
    assert urls and all(u.startswith(("file://", "data:")) for u in urls), urls
    assert browser.execute_script("return performance.getEntriesByType('resource').length") == 0
    width, height = browser.execute_script(
        "return [document.documentElement.scrollWidth, document.documentElement.scrollHeight]"
    )
    assert width <= 1280 and height <= 800, (width, height)  # one screen at 1280x800, no scrolling
    assert seconds < 10, seconds
    shot = save_screenshot(browser, tmp_path, "explorer_synthetic_maze.png")
    assert shot.stat().st_size > 20_000  # a drawn page, not a blank one


@pytest.mark.slow  # drives headless Chromium
def test_opens_with_the_network_off(browser, mc_run):
    out, _ = mc_run
    offline = {"offline": True, "latency": 0, "downloadThroughput": -1, "uploadThroughput": -1}
    browser.execute_cdp_cmd("Network.enable", {})
    browser.execute_cdp_cmd("Network.emulateNetworkConditions", offline)
    try:
        open_page(browser, out / "explorer.html")
        assert console_errors(browser) == []
        assert browser.execute_script("return document.querySelectorAll('#policy-exact [data-action]').length") > 0
    finally:
        browser.execute_cdp_cmd("Network.emulateNetworkConditions", {**offline, "offline": False})


@pytest.mark.slow  # drives headless Chromium
def test_clicked_cell_and_action_show_the_tables_values(browser, mc_run):
    out, tables = mc_run
    S = tables["P"].shape[0]
    open_page(browser, out / "explorer.html")
    for s, a in ((17, 1), (42, 3)):
        browser.find_element("css selector", f"#map-exact rect[data-state='{s}']").click()
        browser.find_element("css selector", f"#action-{a}").click()
        state = browser.execute_script("return window.crlExplorer.state()")
        assert (state["s"], state["a"]) == (s, a)
        exact_shown, learned_shown = shown_map(browser, "map-exact", S), shown_map(browser, "map-learned", S)
        np.testing.assert_allclose(exact_shown, tables["log_ratio"][s, a], atol=6e-5)  # 4 decimals of float32
        np.testing.assert_allclose(learned_shown, tables["logits"][s, a], atol=6e-5)
        np.testing.assert_allclose(
            shown_map(browser, "map-diff", S), tables["logits"][s, a] - tables["log_ratio"][s, a], atol=6e-5
        )
        g = state["g"]
        readout = float(browser.find_element("id", "readout-selected-exact").text)
        assert readout == pytest.approx(tables["log_ratio"][s, a, g], abs=6e-5)
    assert console_errors(browser) == []


def check_goal_views(driver, tables, g: int, learned_key: str, exact_key: str) -> None:
    """Arrows, reach probabilities and disagreement marks of the two policy maps against the truth computed here."""
    P = tables["P"]
    S = P.shape[0]
    driver.find_element("css selector", f"#policy-exact rect[data-state='{g}']").click()
    assert driver.execute_script("return window.crlExplorer.state().g") == g
    starts = np.arange(S) != g  # the goal cell shows "G", no arrow
    want_learned, want_exact = greedy(tables[learned_key])[:, g], greedy(tables[exact_key])[:, g]
    np.testing.assert_array_equal(shown_arrows(driver, "policy-learned", S)[starts], want_learned[starts])
    np.testing.assert_array_equal(shown_arrows(driver, "policy-exact", S)[starts], want_exact[starts])
    np.testing.assert_allclose(shown_map(driver, "policy-learned", S), reach(P, greedy(tables[learned_key]), g),
                               atol=6e-5)  # fmt: skip
    np.testing.assert_allclose(shown_map(driver, "policy-exact", S), reach(P, greedy(tables[exact_key]), g), atol=6e-5)
    # A disagreement: the two actions lead to different next-state distributions.
    differ = ~np.all(np.isclose(P[np.arange(S), want_learned], P[np.arange(S), want_exact]), axis=1) & starts
    marked = np.array([int(v) for _, v in sorted(attributes(driver, "#policy-exact rect.cell", "data-state",
                                                            "data-disagree"), key=lambda x: int(x[0]))])  # fmt: skip
    np.testing.assert_array_equal(marked, differ.astype(int))
    assert driver.find_element("id", "policy-heading").get_attribute("data-disagree") == str(differ.sum())


@pytest.mark.slow  # drives headless Chromium
def test_chosen_goal_shows_the_greedy_policies(browser, mc_run, tmp_path):
    out, tables = mc_run
    open_page(browser, out / "explorer.html")
    for g in (0, 33):
        check_goal_views(browser, tables, g, "logits", "log_ratio")
    assert browser.find_element("id", "policy-heading").get_attribute("data-disagree") != "0"  # the noise shows
    save_screenshot(browser, tmp_path, "explorer_synthetic_maze_goal.png")
    assert console_errors(browser) == []


@pytest.mark.slow  # drives headless Chromium
def test_keyboard_moves_the_selection(browser, mc_run):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    out, tables = mc_run
    env = gridworlds.make("maze")
    open_page(browser, out / "explorer.html")
    browser.execute_script("window.crlExplorer.select(0, 4, 10)")
    r, c = env.cells[0]
    ActionChains(browser).send_keys(Keys.ARROW_RIGHT).perform()
    assert browser.execute_script("return window.crlExplorer.state().s") == env.state_of[r, c + 1]
    ActionChains(browser).send_keys(Keys.ARROW_DOWN).perform()  # (2, 2) is a wall: jump to the next free cell down
    column = [env.state_of[rr, c + 1] for rr in range(r + 1, env.height) if env.state_of[rr, c + 1] >= 0]
    assert browser.execute_script("return window.crlExplorer.state().s") == column[0]
    ActionChains(browser).key_down(Keys.SHIFT).send_keys(Keys.ARROW_LEFT).key_up(Keys.SHIFT).send_keys("2").perform()
    rg, cg = env.cells[10]
    state = browser.execute_script("return window.crlExplorer.state()")
    assert state["g"] == next(env.state_of[rg, cc] for cc in range(cg - 1, -1, -1) if env.state_of[rg, cc] >= 0)
    assert state["a"] == 1
    learned = shown_map(browser, "map-learned", tables["P"].shape[0])
    np.testing.assert_allclose(learned, tables["logits"][state["s"], 1], atol=6e-5)


@pytest.mark.slow  # drives headless Chromium
def test_scatter_hover_and_click_name_the_triple(browser, mc_run):
    from selenium.webdriver.common.action_chains import ActionChains

    out, tables = mc_run
    open_page(browser, out / "explorer.html")
    canvas = browser.find_element("id", "scatter")
    box = browser.execute_script("const b = arguments[0].getBoundingClientRect(); return [b.width, b.height]", canvas)
    # The extreme learned logit is alone at the top of the cloud, so the pointer finds exactly that point.
    s, a, g = np.unravel_index(np.argmax(tables["logits"]), tables["logits"].shape)
    x, y = browser.execute_script(f"return window.crlExplorer.scatterPixel({s}, {a}, {g})")
    ActionChains(browser).move_to_element_with_offset(canvas, x - box[0] / 2, y - box[1] / 2).perform()
    tooltip = browser.find_element("id", "tooltip")
    assert tooltip.is_displayed()
    assert tooltip.get_attribute("data-triple") == f"{s},{a},{g}"
    assert f"{tables['logits'][s, a, g]:.4f}" in tooltip.text
    ActionChains(browser).click().perform()
    state = browser.execute_script("return window.crlExplorer.state()")
    assert (state["s"], state["a"], state["g"]) == (s, a, g)


@pytest.mark.slow  # drives headless Chromium
def test_td_run_shows_the_target_policy_views(browser, td_run, tmp_path):
    out, tables = td_run
    S = tables["P"].shape[0]
    open_page(browser, out / "explorer.html")
    assert console_errors(browser) == []
    state = browser.execute_script("return window.crlExplorer.state()")
    assert (state["reference"], state["learned"]) == ("target", "td")
    s, a = 5, 2
    browser.find_element("css selector", f"#map-learned rect[data-state='{s}']").click()
    browser.find_element("css selector", f"#action-{a}").click()
    np.testing.assert_allclose(shown_map(browser, "map-exact", S), tables["log_ratio"][s, a], atol=6e-5)
    np.testing.assert_allclose(shown_map(browser, "map-learned", S), tables["logits"][s, a], atol=6e-5)
    check_goal_views(browser, tables, 40, "logits", "log_ratio")
    save_screenshot(browser, tmp_path, "explorer_synthetic_td.png")
    # The Monte Carlo critic on the same data, against the data policy's ratio.
    browser.find_element("id", "learned-mc").click()
    browser.find_element("id", "ref-data").click()
    np.testing.assert_allclose(shown_map(browser, "map-exact", S), tables["mc_log_ratio"][s, a], atol=6e-5)
    np.testing.assert_allclose(shown_map(browser, "map-learned", S), tables["mc_logits"][s, a], atol=6e-5)
    check_goal_views(browser, tables, 7, "mc_logits", "mc_log_ratio")
    assert console_errors(browser) == []


@pytest.mark.slow  # drives headless Chromium
def test_four_rooms_run_loads_fast(browser, tmp_path):
    if not (FOUR_ROOMS_RUN / "tables.npz").is_file():
        pytest.skip(f"no four_rooms run at {FOUR_ROOMS_RUN}")
    page = explorer.write_explorer(FOUR_ROOMS_RUN / "tables.npz", FOUR_ROOMS_RUN / "metrics.json", tmp_path / "x.html")
    seconds = open_page(browser, page)
    print(f"four_rooms explorer: {page.stat().st_size / 1e6:.2f} MB, ready after {seconds:.2f} s")
    assert seconds < 10 and console_errors(browser) == []
    width, height = browser.execute_script(
        "return [document.documentElement.scrollWidth, document.documentElement.scrollHeight]"
    )
    assert width <= 1280 and height <= 800, (width, height)
    save_screenshot(browser, tmp_path, "explorer.png")
    # A second view for the README: start in the bottom-left room moving right, goal in the top-right room, the
    # pointer on that triple in the scatter.
    from selenium.webdriver.common.action_chains import ActionChains

    env = gridworlds.make("four_rooms")
    s, a, g = env.state_of[9, 3], gridworlds.RIGHT, env.state_of[2, 9]
    browser.execute_script(f"window.crlExplorer.select({s}, {a}, {g})")
    canvas = browser.find_element("id", "scatter")
    x, y = browser.execute_script(f"return window.crlExplorer.scatterPixel({s}, {a}, {g})")
    w, h = browser.execute_script("const b = arguments[0].getBoundingClientRect(); return [b.width, b.height]", canvas)
    ActionChains(browser).move_to_element_with_offset(canvas, x - w / 2, y - h / 2).perform()
    assert browser.find_element("id", "tooltip").is_displayed()
    assert browser.execute_script("return document.documentElement.scrollWidth") <= 1280  # the tooltip stays inside
    save_screenshot(browser, tmp_path, "explorer_four_rooms_goal.png")
    assert console_errors(browser) == []


@pytest.mark.slow  # drives headless Chromium
def test_held_out_goals_are_marked(browser, tmp_path):
    held_out = (3, 17, 41)
    page = write_run(tmp_path / "held_out", held_out=held_out, seed=2)
    open_page(browser, page)
    assert console_errors(browser) == []
    for map_id in ("map-exact", "map-learned", "map-diff"):
        marked = sorted(int(v[0]) for v in attributes(browser, f"#{map_id} [data-held-out]", "data-held-out"))
        assert marked == list(held_out), map_id
    assert attributes(browser, "#policy-exact [data-held-out]", "data-held-out") == []  # maps over starts: none
    heading = browser.find_element("id", "policy-heading")
    for g, flag in ((17, "1"), (18, "0")):
        browser.execute_script(f"window.crlExplorer.select(0, 4, {g})")
        assert heading.get_attribute("data-held-out") == flag
        assert heading.text.startswith("held-out goal") == (flag == "1")
    width, height = browser.execute_script(
        "return [document.documentElement.scrollWidth, document.documentElement.scrollHeight]"
    )
    assert width <= 1280 and height <= 800, (width, height)  # the split metrics still fit one screen
    save_screenshot(browser, tmp_path, "explorer_synthetic_held_out.png")


@pytest.mark.slow  # drives headless Chromium
def test_a_run_on_sampled_goals_shows_those_goals_only(browser, tmp_path):
    """Only the sampled goals are coloured and can be chosen; their values, arrows and reach probabilities are those
    of the dense truth's columns (the map is small enough to have one)."""
    goals = (0, 17, 33, 40)
    page, dense = write_sampled_run(tmp_path, goals)
    open_page(browser, page)
    assert console_errors(browser) == []
    assert browser.execute_script("return window.crlExplorer.goals") == list(goals)
    for s, a in ((5, 1), (22, 4)):
        browser.find_element("css selector", f"#map-exact rect[data-state='{s}']").click()
        browser.find_element("css selector", f"#action-{a}").click()
        shown = attributes(browser, "#map-learned rect.cell", "data-state", "data-value")
        coloured = sorted(int(state) for state, value in shown if value)
        assert coloured == sorted(goals)
        values = {int(state): float(value) for state, value in shown if value}
        np.testing.assert_allclose([values[g] for g in goals], dense["logits"][s, a, list(goals)], atol=6e-5)
    for g in (17, 40):
        check_goal_views(browser, dense, g, "logits", "log_ratio")  # arrows, reach and marks against the dense truth
    browser.find_element("css selector", "#policy-exact rect[data-state='21']").click()  # not a sampled goal
    assert browser.execute_script("return window.crlExplorer.state().g") == 40
    assert "4 sampled goals" in browser.find_element("id", "policy-heading").text
    assert browser.execute_script("return window.crlExplorer.scatterPixel(5, 1, 21)") is None
    assert console_errors(browser) == []
