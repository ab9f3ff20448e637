"""How the pipeline scales with the campaign: 1, 10 and 100 seeds.

Each stage is the apps' own entry point (:func:`~damperml.apps.simulate.simulate_campaign`,
:func:`~damperml.apps.features.build_features`, :func:`~damperml.apps.train.train`, what the
console scripts run after Hydra's composition), run in a fresh child process so that its peak
memory is its own (``ru_maxrss`` of the process and of its worker processes). The campaign is
the diagnosis protocol (``experiment=diagnosis``: 1 m excitation, sensor noise, payload,
transmissibility features) shrunk to a **short track section** so that 100 seeds fit in a few
minutes on 2 cores: Sc1-Sc8 at 120 km/h over the first ``--track-m`` metres (default 1000 m;
the whole track is 7725 m), one batch of 8 runs per seed, ``simulate.n_jobs=2`` (the default).

* **simulate**: the N seeds into a new campaign (wall time, runs per second, peak RSS of the
  parent and of the largest worker);
* **features**: the transmissibility features of those 8 N runs (500 m windows, 50 % overlap);
* **train**: ``model=mlp1`` with ``recipe=learning`` for a fixed ``--epochs`` (no early
  stopping, so the time is proportional to the data) on the N seeds, validated and tested on
  two held-out seeds (a campaign simulated once, not timed), logged to a temporary MLflow
  store like any run.

A linear fit ``t = a + b N`` per stage (from the three points) gives the cost of one more seed
``b``, and ``a``, what does not grow (imports, numba's cache, MLflow). Writes
``benchmarks/results/bench_scaling.json``.

Usage: ``python benchmarks/bench_scaling.py [--seeds 1 10 100] [--track-m 1000] [--epochs 30]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
HELDOUT_SEEDS = (1000, 1001)


def overrides(root: Path, n_seeds: int, track_m: float, epochs: int) -> list[str]:
    """The composed config of one measurement (campaign ``scale-<N>``)."""
    seeds = ",".join(str(s) for s in range(n_seeds))
    return [
        f"paths.root_dir={root}", "experiment=diagnosis", "model=mlp1",
        f"simulate.campaign=scale-{n_seeds}", f"simulate.seeds=[{seeds}]",
        "simulate.speed_sampling=null", "simulate.speeds_kmh=[120]", f"simulate.s_end_m={track_m}",
        f"features.campaign=scale-{n_seeds}", f"features.version=scale-{n_seeds}",
        f"trainer.epochs={epochs}", "trainer.early_stopping_patience=null",
        "trainer.restore_best=false", "trainer.progress=false",
        f"split.train.seeds=[{seeds}]", f"split.val.seeds=[{HELDOUT_SEEDS[0]}]",
        f"split.test.seeds=[{HELDOUT_SEEDS[1]}]",
        "tracking.experiment_name=damperml-bench-scaling",
    ]


def stage(name: str, ovr: list[str]) -> dict:
    """Run one stage in this process (the child) and return its measurements."""
    os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
    from damperml.io import compose_config

    cfg = compose_config(*ovr)
    t0 = time.perf_counter()
    if name == "simulate":
        from damperml.apps.simulate import simulate_campaign

        n_runs = len(simulate_campaign(cfg))
    elif name == "heldout":
        from damperml.apps.simulate import simulate_campaign

        n_runs = len(simulate_campaign(cfg))
    elif name == "features":
        from damperml.apps.features import build_features
        from damperml.ml.datasets import load_dataset

        build_features(cfg)
        n_runs = len(list((Path(cfg.paths.raw_dir) / str(cfg.simulate.campaign)).glob("*.npz")))
        n_windows = len(load_dataset(cfg.paths.features_dir, str(cfg.features.version)))
    elif name == "dataset":  # the training dataset: N seeds + the held-out ones (not timed)
        from damperml.apps.features import build_features

        build_features(cfg)
        n_runs = 0
    elif name == "train":
        from damperml.apps.train import train

        out = train(cfg)
        n_runs = len(out["model"].history)
    else:
        raise ValueError(f"stage = {name!r}")
    wall = time.perf_counter() - t0
    res = {"stage": name, "wall_s": wall, "n": n_runs,
           "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
           "peak_worker_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}
    if name == "features":
        res["n_windows"] = n_windows
    return res


def child(name: str, ovr: list[str]) -> dict:
    """:func:`stage` in a fresh Python process (its own peak memory, its own imports)."""
    proc = subprocess.run([sys.executable, __file__, "--child", name, "--", *ovr],
                          capture_output=True, text=True, check=False,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})
    if proc.returncode != 0:
        raise RuntimeError(f"stage {name} failed:\n{proc.stderr[-4000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 10, 100])
    parser.add_argument("--track-m", type=float, default=1000.0)
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--child", default=None)
    parser.add_argument("rest", nargs="*")
    args = parser.parse_args()
    if args.child:
        print(json.dumps(stage(args.child, args.rest)))
        return

    with tempfile.TemporaryDirectory(prefix="bench-scaling-") as tmp:
        root = Path(tmp)

        held = overrides(root, 1, args.track_m, args.epochs)
        held += ["simulate.campaign=scale-heldout",
                 f"simulate.seeds=[{','.join(map(str, HELDOUT_SEEDS))}]"]
        child("heldout", held)
        store = root / "mlflow.db"
        os.environ["MLFLOW_TRACKING_URI"] = f"sqlite:///{store}"
        rows = []
        for n in args.seeds:
            ovr = overrides(root, n, args.track_m, args.epochs)
            sim = child("simulate", ovr)
            feat = child("features", ovr)
            train_ovr = [*ovr, f"features.campaign=[scale-{n},scale-heldout]",
                         f"features.version=scale-{n}-train"]
            child("dataset", train_ovr)
            trn = child("train", train_ovr)
            row = {"seeds": n, "runs": sim["n"], "windows": feat["n_windows"],
                   "simulate": sim, "features": feat, "train": trn}
            rows.append(row)
            print(f"{n:4d} seeds, {sim['n']:4d} runs: simulate {sim['wall_s']:7.1f} s "
                  f"({sim['n'] / sim['wall_s']:.2f} runs/s, parent {sim['peak_rss_mb']:.0f} MB, "
                  f"worker {sim['peak_worker_rss_mb']:.0f} MB); features {feat['wall_s']:6.1f} s "
                  f"({feat['n'] / feat['wall_s']:.1f} runs/s, {feat['peak_rss_mb']:.0f} MB); "
                  f"train {trn['wall_s']:6.1f} s ({trn['n']} epochs, {trn['peak_rss_mb']:.0f} MB)",
                  flush=True)
    fits = {}
    if len(rows) >= 2:
        x = np.array([r["seeds"] for r in rows], dtype=float)
        for name in ("simulate", "features", "train"):
            y = np.array([r[name]["wall_s"] for r in rows])
            b, a = np.polyfit(x, y, 1)
            pred = a + b * x
            r2 = 1 - np.sum((y - pred) ** 2) / max(np.sum((y - y.mean()) ** 2), 1e-12)
            fits[name] = {"intercept_s": float(a), "s_per_seed": float(b), "r2": float(r2)}
            print(f"{name}: t = {a:.2f} s + {b:.3f} s x seeds (R^2 {r2:.4f})")
    load = os.getloadavg()
    out = {"track_m": args.track_m, "epochs": args.epochs, "speed_kmh": 120.0,
           "scenarios": 8, "n_jobs": 2, "cpu_count": os.cpu_count(),
           "load_avg_at_end": load, "rows": rows, "linear_fits": fits}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "bench_scaling.json").write_text(json.dumps(out, indent=2) + "\n")
    print(f"load average at the end {load[0]:.2f}; wrote {RESULTS / 'bench_scaling.json'}")


if __name__ == "__main__":
    main()
