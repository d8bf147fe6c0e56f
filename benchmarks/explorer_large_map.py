"""The explorer on ``large_maze`` (10^4 states, 100 sampled goals): the page's size and how long headless Chromium
takes to draw it.

    python benchmarks/explorer_large_map.py [--out benchmarks/results/explorer_large_map.json]

Runs a short ``crl-compare --layout large_maze --html`` (a few hundred training steps: the page, not the critic, is
measured), then loads ``explorer.html`` three times in headless Chromium at 1280 x 800 and records the seconds until
the script reports ready, the console errors, whether the page fits the screen, and the seconds one selection change
takes. Needs chromium, chromedriver and selenium (``.ci/run`` installs them).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "explorer_large_map.json"
COMPARE = ["--layout", "large_maze", "--n-trajectories", "2000", "--length", "100", "--n-steps", "300"]
COMPARE += ["--horizon", "1000", "--impl", "solutions", "--quiet", "--html"]


def _driver():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium") or shutil.which("chromium-browser")
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 f"--user-data-dir={tempfile.mkdtemp(prefix='crl-bench-')}"):  # fmt: skip
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)
    driver.execute_cdp_cmd(
        "Emulation.setDeviceMetricsOverride", {"width": 1280, "height": 800, "deviceScaleFactor": 1, "mobile": False}
    )
    return driver


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        run = Path(scratch) / "run"
        start = time.perf_counter()
        cmd = [sys.executable, "-m", "crl_compare.cli", *COMPARE, "--out", str(run)]
        subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
        compare_seconds = time.perf_counter() - start
        page = run / "explorer.html"
        driver = _driver()
        try:
            loads = []
            for _ in range(3):
                driver.get("about:blank")
                t = time.perf_counter()
                driver.get(page.as_uri())
                while not driver.execute_script("return !!(window.crlExplorer && window.crlExplorer.ready)"):
                    time.sleep(0.02)
                loads.append(round(time.perf_counter() - t, 2))
            errors = [e["message"] for e in driver.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
            root = "document.documentElement"
            size = driver.execute_script(f"return [{root}.scrollWidth, {root}.scrollHeight]")
            goals = driver.execute_script("return window.crlExplorer.goals")
            t = time.perf_counter()
            driver.execute_script("window.crlExplorer.select(5000, 1, arguments[0])", goals[len(goals) // 2])
            select_seconds = round(time.perf_counter() - t, 2)
        finally:
            driver.quit()
        metrics = json.loads((run / "metrics.json").read_text())
        result = {
            "command": "crl-compare " + " ".join(COMPARE) + " --out DIR",
            "date": time.strftime("%Y-%m-%d"),
            "machine": {
                "cores": os.cpu_count(),
                "cpu": platform.processor() or platform.machine(),
                "python": platform.python_version(),
            },  # fmt: skip
            "compare_seconds": round(compare_seconds, 1),
            "n_states": metrics["n_states"],
            "n_goals_run": metrics["n_goals"],
            "n_goals_page": len(goals),
            "page_mb": round(page.stat().st_size / 1e6, 2),
            "ready_seconds": loads,
            "select_seconds": select_seconds,
            "console_errors": errors,
            "page_size_px": size,
            "fits_1280x800": size[0] <= 1280 and size[1] <= 800,
        }
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    return 0 if not result["console_errors"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
