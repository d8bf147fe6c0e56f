"""Issue 21's table, every row measured in one session on one machine: the training step against the fastest bare
PyTorch loop, the default ``crl-compare`` run old against new (with its metrics, three seeds), the TD run, the suite
times and the exact truth at 10^4 states.

    python benchmarks/performance_table.py              # every step: 18.5 minutes on two quiet cores at 4144f82
    python benchmarks/performance_table.py --steps quick fast_preset   # only these, added to machine.json
    python benchmarks/performance_table.py --table-only # rewrite the table from the files below

It runs, one after another (never two at once), the benchmarks that own each measurement, each writing its own file
as it always does:

==========================================  ==========================================================
``training_step.py --rounds 7 --steps 20``  ``results/performance/training_step.json``
``main_job.py compare --seeds 0 1 2``        ``results/main_job.json``, key ``compare_table``
``main_job.py one --base l2:fast ...``       ``results/main_job.json``, key ``fast_preset_table`` (2000 x 100)
``main_job.py one --config n_steps=700,...`` ``results/main_job.json``, key ``quick_table`` (the report's quick run)
``td_main_job.py --rounds 2``                ``results/td_main_job.json``, its last session
``suite_times.py --meta --fork-server-only`` ``results/performance/suite_times.json``
``exact_scale.py --slips 0.1 --repeats 2``   ``results/performance/exact_scale.json``
``main_job.py pareto``                       ``results/main_job.json``, key ``pareto`` (no training)
==========================================  ==========================================================

then writes ``results/performance/README.md`` (the table, with each row's target) and ``machine.json`` (the machine:
CPU, cores, memory, kernel, Python, torch, the load average before and after, and the CPU time the hypervisor took
from this machine, ``steal``, from ``/proc/stat``). On a machine that is not quiet the seconds are upper bounds.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from statistics import median

from suite_times import machine  # this folder is first on sys.path when run as a script

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
OUT = RESULTS / "performance"
PY = sys.executable
MAIN_JOB_KEY = "compare_table"
#: ``main_job.py one`` appends to its key: the table reads each key's last three runs (seeds 0, 1, 2).
FAST_KEY, QUICK_KEY = "fast_preset_table", "quick_table"
STEPS = [
    ("training_step", [PY, "benchmarks/training_step.py", "--rounds", "7", "--steps", "20",
                       "--out", str(OUT / "training_step.json")]),
    ("main_job", [PY, "benchmarks/main_job.py", "compare", "--seeds", "0", "1", "2", "--key", MAIN_JOB_KEY]),
    ("fast_preset", [PY, "benchmarks/main_job.py", "one", "--key", FAST_KEY, "--base", "l2:fast",
                     "--settings", "n_trajectories=2000", "--seeds", "0", "1", "2"]),
    ("quick", [PY, "benchmarks/main_job.py", "one", "--key", QUICK_KEY, "--settings", "n_trajectories=3000",
               "--config", "n_steps=700,batch_size=256,lr=0.006", "--seeds", "0", "1", "2"]),
    ("td_main_job", [PY, "benchmarks/td_main_job.py", "--rounds", "2"]),
    ("suite_times", [PY, "benchmarks/suite_times.py", "--meta", "--fork-server-only", "--repeats", "2",
                     "--out", str(OUT / "suite_times.json")]),
    ("exact_scale", [PY, "benchmarks/exact_scale.py", "--slips", "0.1", "--repeats", "2",
                     "--out", str(OUT / "exact_scale.json")]),
    ("pareto", [PY, "benchmarks/main_job.py", "pareto"]),  # the fronts, with this session's compare_table runs
]  # fmt: skip


def cpu_ticks() -> dict[str, int]:
    """The machine's CPU time so far, in clock ticks: ``busy`` (user, nice, system, irq, softirq), ``idle``
    (idle, iowait) and ``steal`` (time the hypervisor ran something else while this machine wanted to run)."""
    fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    user, nice, system, idle, iowait, irq, softirq, steal = (int(x) for x in fields[:8])
    return {"busy": user + nice + system + irq + softirq, "idle": idle + iowait, "steal": steal}


def run_all(only: list[str] | None = None) -> None:
    """Run every step (``only``: those steps, added to the existing ``machine.json`` with their own times)."""
    OUT.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                           text=True).stdout.strip()  # fmt: skip
    record = {
        "commit": commit.stdout.strip() + (" (with uncommitted changes)" if dirty else ""),
        "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "machine": machine(),
        "steps": [],
    }
    if only:
        earlier = json.loads((OUT / "machine.json").read_text())
        earlier["steps"] = [step for step in earlier["steps"] if step["name"] not in only]
        earlier.setdefault("later_steps_commit", record["commit"])
        record = earlier
    for name, cmd in STEPS:
        if only and name not in only:
            continue
        started = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
        before, load_before, start = cpu_ticks(), os.getloadavg(), time.perf_counter()
        print(f"== {name}: {' '.join(cmd[1:])}", flush=True)
        subprocess.run(cmd, cwd=ROOT, check=True)
        after = cpu_ticks()
        total = sum(after.values()) - sum(before.values())
        record["steps"].append({
            "name": name, "command": " ".join(["python", *cmd[1:]]), "started": started,
            "seconds": round(time.perf_counter() - start, 1),
            "load_average_before": [round(x, 2) for x in load_before],
            "load_average_after": [round(x, 2) for x in os.getloadavg()],
            "steal_share": round((after["steal"] - before["steal"]) / max(total, 1), 3),
            "idle_share": round((after["idle"] - before["idle"]) / max(total, 1), 3),
            **({"later": True} if only else {}),
        })  # fmt: skip
    record["later_steps_finished" if only else "finished"] = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    (OUT / "machine.json").write_text(json.dumps(record, indent=1) + "\n")


def _range(values: list[float], unit: str = " s", digits: int = 1) -> str:
    lo, hi = f"{min(values):.{digits}f}", f"{max(values):.{digits}f}"
    return f"{lo}{unit}" if lo == hi else f"{lo}-{hi}{unit}"


def table() -> str:
    record = json.loads((OUT / "machine.json").read_text())
    m = record["machine"]
    step = json.loads((OUT / "training_step.json").read_text())
    main = json.loads((RESULTS / "main_job.json").read_text())[MAIN_JOB_KEY]
    td = json.loads((RESULTS / "td_main_job.json").read_text())["threads_1"][-1]
    suites = json.loads((OUT / "suite_times.json").read_text())["wall_range_seconds"]
    exact = json.loads((OUT / "exact_scale.json").read_text())["results_by_slip"]["0.1"]
    steal = max(s["steal_share"] for s in record["steps"])
    later = [s["name"] for s in record["steps"] if s.get("later")]
    later_text = (
        f" (the steps {', '.join(later)} at commit {record['later_steps_commit']}, until "
        f"{record['later_steps_finished'][11:]})"
        if later
        else ""
    )
    lines = [
        "# Issue 21's table: one session, one machine",
        "",
        f"Written by `python benchmarks/performance_table.py` at commit {record['commit']}, "
        f"{record['started']} to {record['finished'][11:]}{later_text}, on a {m['cores']}-core {m['cpu']} with "
        f"{m['memory_gib']} GiB and no GPU ({m['platform']}, Python {m['python']}, torch {m['torch']}), nothing "
        f"else running; the hypervisor took up to {100 * steal:.0f}% of the CPU time during a step (`machine.json`: "
        "load averages and steal per step). Ranges are over the repeats; every run is a fresh process.",
        "",
        "| what | target | measured | met |",
        "| --- | --- | --- | :-: |",
    ]
    for row in step["rows"]:
        ratio = row["project_over_bare"]["wall"]
        lines.append(
            f"| training step, `{row['setting']}` (batch {row['config']['batch_size']}): the project's against the "
            f"fastest bare PyTorch loop | <= 1.2x | {ratio['median']:.2f}x (median of {row['rounds']}; "
            f"{ratio['min']:.2f}-{ratio['max']:.2f}x), {row['project_ms_per_step']['wall']['median']:.1f} against "
            f"{row['bare_ms_per_step']['wall']['median']:.1f} ms | {_met(ratio['median'] <= 1.2)} |"
        )
    old, new = main["summary"]["old"], main["summary"]["new"]
    ratios = main["new_over_old"]["cpu_seconds"]
    lines.append(
        f"| default `crl-compare` run, {main['old_commit']} against now (seeds 0, 1, 2, alternating) | <= 0.5x | "
        f"{_range(old['wall_seconds']['all'])} against {_range(new['wall_seconds']['all'])} wall, "
        f"{min(ratios):.2f}-{max(ratios):.2f}x CPU | {_met(max(ratios) <= 0.5)} |"
    )
    for label, key, target, fmt, ok in (
        ("Pearson", "pearson", ">= 0.97", "{:.4f}", lambda v: v >= 0.97),
        ("excess loss", "excess_loss", "<= 3%", "{:.2%}", lambda v: v <= 0.03),
        ("greedy reach", "reach_rate_learned", ">= 92% (goal 97%)", "{:.2%}", lambda v: v >= 0.92),
    ):
        values = " / ".join(fmt.format(v) for v in new[key]["all"])
        met = ok(new[key]["all"][0]) and ok(median(new[key]["all"]))
        was = " / ".join(fmt.format(v) for v in old[key]["all"])
        lines.append(
            f"| its {label}, seeds 0 / 1 / 2 (median) | {target}, seed 0 and median | {values} "
            f"({fmt.format(median(new[key]['all']))}); before: {was} | {_met(met)} |"
        )
    jobs = json.loads((RESULTS / "main_job.json").read_text())
    for key, label in ((FAST_KEY, "the `l2` `fast` preset on 2000 x 100 transitions"),
                       (QUICK_KEY, "the report's quick run (3000 x 100, 700 steps of 256, lr 0.006)")):  # fmt: skip
        runs = jobs[key][-3:]
        excess, wall = [r["excess_loss"] for r in runs], [r["wall_seconds"] for r in runs]
        lines.append(
            f"| {label}, seeds 0 / 1 / 2: excess loss, whole run | <= 8%, <= 20 s | "
            f"{' / '.join(f'{100 * e:.2f}%' for e in excess)}, {_range(wall)} | "
            f"{_met(max(excess) <= 0.08 and max(wall) <= 20)} |"
        )
    td_new, td_old = td["runs"]["new"], td["runs"]["old"]
    lines.append(
        f"| `crl-compare --method td` (whole command) | <= 30 s | {_range([r['wall_seconds'] for r in td_new])} "
        f"(before, {td['old_commit']}: {_range([r['wall_seconds'] for r in td_old])}); Pearson "
        f"{td_new[0]['pearson']:.4f}, tables identical to before: {td['tables_identical']} | "
        f"{_met(max(r['wall_seconds'] for r in td_new) <= 30)} |"
    )
    targets = {"pytest --impl=solutions -n 2 (README": 30, "crl-grade": 20, "meta": 240, "student release": 30}
    for name, by in suites.items():
        limit = next((t for k, t in targets.items() if name.startswith(k)), None)
        target, met = ("-", "-") if limit is None else (f"<= {limit} s", _met(max(by["fork server"]) <= limit))
        lines.append(f"| `{name}` | {target} | {_range(by['fork server'])} | {met} |")
    for key, label in (
        ("goal_occupancy", "goal columns of `M`"), ("marginal", "marginal `m`"), ("optimal", "`Q*` and optimal values"),
        ("goal_q", "`Q` of the optimal policy"), ("reach", "reach probabilities (horizon 1000)"),
        ("all", "the four above in one process"),
    ):  # fmt: skip
        e = exact[key]
        target = "<= 10 s, <= 1 GiB" if key == "all" else "-"
        met = _met(max(e["wall_s"]) <= 10 and e["peak_rss_mib"] <= 1024) if key == "all" else "-"
        lines.append(
            f"| `large_maze` (10^4 states), 100 goals: {label} | {target} | {_range(e['wall_s'], digits=2)}, "
            f"{e['peak_rss_mib']:.0f} MiB peak | {met} |"
        )
    limit = RESULTS / "reach_limit.json"
    if limit.exists():
        rows = json.loads(limit.read_text())["rows"]

        def per_seed(get) -> str:
            return " / ".join(f"{100 * get(r):.1f}" for r in rows)

        lines += [
            "",
            "Greedy reach against its 97% goal (`benchmarks/reach_limit.py`, `../reach_limit.json`, seeds "
            f"{', '.join(str(r['seed']) for r in rows)}): the critic {per_seed(lambda r: r['reach_learned'])}%; a "
            f"table of counts of the same data {per_seed(lambda r: r['reach_count_ratio']['1x'])}%, of 3x the data "
            f"{per_seed(lambda r: r['reach_count_ratio']['3x'])}%. The critic's wrong decisions sit at the pairs "
            f"the data seldom links: {per_seed(lambda r: r['wrong_decision_share_rare_pairs'])}% of those against "
            f"{per_seed(lambda r: r['wrong_decision_share_other_pairs'])}% of the others.",
        ]
    fronts = jobs["pareto"]
    best, medians = fronts["best_within_120_cpu_seconds"], fronts["front_of_seed_medians_2026_12_25"]
    lines += [
        "",
        f"Time against reach (`main_job.json`, key `pareto`): the best reach within 2 minutes in the searches "
        f"({fronts['n_runs']} runs of seed 0, 17 Dec, a shared machine) {100 * best['reach']:.1f}% "
        f"({best['setting']}, {best['cpu_seconds']} CPU s); the front of seed medians of the quiet runs: "
        + "; ".join(f"{m['setting']} {100 * m['median_reach']:.1f}% at {m['cpu_seconds']} CPU s" for m in medians)
        + ".",
    ]
    return "\n".join(lines) + "\n"


def _met(ok: bool) -> str:
    return "yes" if ok else "**no**"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--table-only", action="store_true", help="rewrite README.md from the files already written")
    parser.add_argument("--steps", nargs="+", choices=[name for name, _ in STEPS], help="run only these steps")
    args = parser.parse_args()
    if not args.table_only:
        run_all(args.steps)
    text = table()
    (OUT / "README.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
