"""Run every ``benchmarks/bench_*.py`` and print one table of their headline figures.

Each benchmark is a standalone script that writes ``benchmarks/results/<name>.json``. This
runner starts them one after the other (``sys.executable <script>``, so with the venv it runs
under), keeps going when one fails, reads the JSON files, prints a Markdown table of the
headline figures (and writes it to ``benchmarks/results/summary.md``, the figures also to
``summary.json``), and exits non-zero if any benchmark failed or did not (re)write its JSON.

Usage::

    .venv/bin/python benchmarks/run_all.py                    # all benchmarks (make bench)
    .venv/bin/python benchmarks/run_all.py --quick            # the scripts' shorter settings
    .venv/bin/python benchmarks/run_all.py --only features    # bench_features.py only
    .venv/bin/python benchmarks/run_all.py --summary-only     # table from existing results

Timings depend on the machine and its load; every result file records the machine (CPU
count, load average), and the table's last column repeats its note.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"

Getter = str | Callable[[dict], Any]

# Headline figures per benchmark: (label, dotted JSON path or function of the JSON, unit).
def _study_speedup(res: dict) -> float:
    """bench_simulation: the speed-up at equal accuracy of the study's scheme (its integrator
    at its substeps, as the default dataset ran)."""
    d = res["default_dataset"]
    return next(e["speedup"] for e in res["speedup"]["equal_accuracy"]
                if (e["integrator"], e["substeps"]) == (d["integrator"], d["substeps"]))


# A benchmark not listed here gets its top-level numbers (see _generic_headlines).
HEADLINES: dict[str, list[tuple[str, Getter, str]]] = {
    "bench_features": [
        ("features of the default dataset (16 runs x 6 sections), vectorised", "fast_features_s",
         "s"),
        ("same with scipy.signal.welch per section and channel", "naive_features_s_for_16_runs",
         "s"),
        ("speed-up of the vectorised features", "speedup", "x"),
        ("build_dataset end to end (read, features, write)", "build_dataset_end_to_end_s", "s"),
        ("max abs difference vectorised vs scipy", "max_abs_difference_fast_vs_naive", ""),
    ],
    "bench_simulation": [
        ("simulate the default dataset (16 runs, whole track), one process",
         "default_dataset.wall_s", "s"),
        ("  target", "default_dataset.target_wall_s", "s"),
        ("same, two processes (one per speed)", "default_dataset.wall_s_two_processes", "s"),
        ("same, damperml-simulate (2 workers, files written)", "linear.campaign.wall_s", "s"),
        ("same, etd2 at 8 substeps (before), one process", "linear.default_dataset_before.wall_s",
         "s"),
        ("peak memory", "default_dataset.peak_rss_MB", "MB"),
        ("speed-up over solve_ivp (Radau) at equal accuracy, the study's scheme",
         lambda d: _study_speedup(d["linear"]), "x"),
        ("  target", "speedup.target_speedup", "x"),
        ("wall time per km of track (8 runs, 160 km/h)", "scaling_length.fit_s_per_km", "s/km"),
        ("share of a step in the contact (linear)", "linear.contact_law.share_of_step", ""),
        ("profile contact: default dataset, one process", "profile.default_dataset.wall_s", "s"),
        ("profile contact: same, two processes (one per speed)",
         "profile.default_dataset.wall_s_two_processes", "s"),
        ("profile contact: same, damperml-simulate (2 workers, files written)",
         "profile.campaign.wall_s", "s"),
        ("  target", "profile.default_dataset.target_wall_s", "s"),
        ("profile contact: same, etd2 at 8 substeps (before), one process",
         "profile.default_dataset_before.wall_s", "s"),
        ("profile contact: speed-up over solve_ivp at equal accuracy, the study's scheme",
         lambda d: _study_speedup(d["profile"]), "x"),
        ("  target", "profile.speedup.target_speedup", "x"),
        ("share of a step in the contact (profile)", "profile.contact_law.share_of_step", ""),
    ],
    "bench_detect": [
        ("Kalman-filter bank per run, section 5 (study campaign)", "current_mean_s_per_run", "s"),
        ("  target", "target_s_per_run", "s"),
        ("same, the bank before issue 14 (same runs, same process)", "reference_mean_s_per_run",
         "s"),
        ("speed-up", "speedup_mean", "x"),
    ],
}

QUICK_ARGS: dict[str, list[str]] = {
    "bench_features": ["--naive-runs", "4", "--repeats", "1"],
    "bench_simulation": ["--quick"],
    "bench_detect": ["--quick"],
}
"""Arguments for ``--quick`` (shorter settings of each script; others run as they are)."""


def _get(data: dict, getter: Getter) -> Any:
    if callable(getter):
        return getter(data)
    value: Any = data
    for part in getter.split("."):
        value = value[int(part)] if isinstance(value, list) else value[part]
    return value


def _format(value: Any, unit: str) -> str:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"{value}{' ' + unit if unit else ''}"
    if not math.isfinite(value):
        return str(value)
    if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e6):
        text = f"{value:.2e}"
    elif abs(value) >= 100:
        text = f"{value:.0f}"
    else:
        text = f"{value:.3g}"
    return f"{text} {unit}".strip()


def _generic_headlines(data: dict) -> list[tuple[str, Getter, str]]:
    """Top-level numeric entries (up to 8) of a benchmark without a HEADLINES entry."""
    out = []
    for key, value in data.items():
        if isinstance(value, int | float) and not isinstance(value, bool):
            unit = "s" if key.endswith("_s") else ""
            out.append((key, key, unit))
    return out[:8]


def machine_note(data: dict) -> str:
    """A short description of the machine a result was measured on."""
    m = data.get("machine") or {}
    cpus = m.get("cpu_count", m.get("cpus"))
    load = m.get("load_average_1min", m.get("load_average_at_start"))
    if isinstance(load, list) and load:
        load = load[0]
    parts = []
    if cpus is not None:
        parts.append(f"{cpus} CPUs")
    if isinstance(load, int | float):
        parts.append(f"load {load:.1f}")
    if m.get("note"):
        parts.append(str(m["note"]))
    return ", ".join(parts)


def discover(bench_dir: Path, only: Sequence[str] = ()) -> list[Path]:
    """The ``bench_*.py`` scripts of ``bench_dir`` in name order, filtered by ``only``.

    Raises
    ------
    ValueError
        A name in ``only`` matches no script.
    """
    scripts = sorted(bench_dir.glob("bench_*.py"))
    if not only:
        return scripts
    wanted = {n if n.startswith("bench_") else f"bench_{n}" for n in only}
    wanted = {n.removesuffix(".py") for n in wanted}
    unknown = sorted(wanted - {s.stem for s in scripts})
    if unknown:
        raise ValueError(
            f"--only {sorted(only)}: no script {unknown} in {bench_dir} "
            f"(have {[s.stem for s in scripts]})"
        )
    return [s for s in scripts if s.stem in wanted]


def run_script(script: Path, args: Sequence[str], timeout_s: float | None) -> tuple[bool, str, float]:
    """Run one benchmark; returns (succeeded, reason if not, wall time [s])."""
    print(f"\n=== {script.name} {' '.join(args)}".rstrip(), flush=True)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, str(script), *args], check=False,
                              cwd=script.parent.parent, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return False, f"timed out after {timeout_s:.0f} s", time.perf_counter() - t0
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        return False, f"exit status {proc.returncode}", wall
    return True, "", wall


def summarise(names: Sequence[str], results_dir: Path,
              status: dict[str, tuple[bool, str, float]]) -> tuple[str, dict, list[str]]:
    """Build the Markdown table from the results; returns (table, figures, failures)."""
    rows = ["| benchmark | figure | value | machine |", "|---|---|---|---|"]
    figures: dict[str, dict[str, Any]] = {}
    failures: list[str] = []
    for name in names:
        ok, reason, _ = status.get(name, (True, "", 0.0))
        path = results_dir / f"{name}.json"
        if not ok:
            failures.append(f"{name}: {reason}")
            rows.append(f"| {name} | **FAILED** ({reason}) | | |")
            continue
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            failures.append(f"{name}: no result file {path}")
            rows.append(f"| {name} | **no result file** | | |")
            continue
        except json.JSONDecodeError as err:
            failures.append(f"{name}: {path} is not valid JSON ({err})")
            rows.append(f"| {name} | **unreadable result** | | |")
            continue
        note = machine_note(data)
        figures[name] = {}
        for i, (label, getter, unit) in enumerate(HEADLINES.get(name) or _generic_headlines(data)):
            try:
                value = _get(data, getter)
                text = _format(value, unit)
                figures[name][label.strip()] = value
            except (KeyError, IndexError, TypeError, ValueError):
                text = "n/a (not in the result)"
            cells = [name if i == 0 else "", label, text, note if i == 0 else ""]
            rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows) + "\n", figures, failures


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", default=(), metavar="NAME",
                    help="run these benchmarks only (features or bench_features)")
    ap.add_argument("--quick", action="store_true", help="shorter settings (QUICK_ARGS)")
    ap.add_argument("--summary-only", action="store_true",
                    help="run nothing; summarise the existing result files")
    ap.add_argument("--timeout", type=float, default=3600.0, help="per benchmark [s]")
    ap.add_argument("--bench-dir", type=Path, default=HERE, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    bench_dir = args.bench_dir.resolve()
    results_dir = bench_dir / "results"
    try:
        scripts = discover(bench_dir, args.only)
    except ValueError as err:
        ap.error(str(err))
    if not scripts:
        print(f"no bench_*.py in {bench_dir}", file=sys.stderr)
        return 1

    status: dict[str, tuple[bool, str, float]] = {}
    if not args.summary_only:
        for script in scripts:
            result_file = results_dir / f"{script.stem}.json"
            before = result_file.stat().st_mtime_ns if result_file.exists() else None
            extra = QUICK_ARGS.get(script.stem, []) if args.quick else []
            ok, reason, wall = run_script(script, extra, args.timeout)
            if ok and (not result_file.exists() or result_file.stat().st_mtime_ns == before):
                ok, reason = False, f"exited 0 but did not write {result_file.name}"
            status[script.stem] = (ok, reason, wall)
            print(f"=== {script.name}: {'ok' if ok else 'FAILED (' + reason + ')'} "
                  f"in {wall:.1f} s", flush=True)

    table, figures, failures = summarise([s.stem for s in scripts], results_dir, status)
    print("\n## Benchmark summary\n")
    print(table)
    if not args.summary_only:
        _atomic_write(results_dir / "summary.md", table)
        _atomic_write(results_dir / "summary.json", json.dumps(
            {"figures": figures, "failures": failures,
             "wall_s": {k: round(v[2], 2) for k, v in status.items()}},
            indent=2, default=str) + "\n")
    if failures:
        print("FAILED: " + "; ".join(failures), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
