"""Speed of the diagnosis protocol: campaign, features, training.

Measured in one run on this machine:

* **campaign**: one diagnosis batch (Sc1-Sc8 over the first ``--track-m`` of the Zmigrod track
  at 120 km/h, sensor noise, 1 m excitation), next to the same batch at the study's 5 m band
  (the reference: the study's input grid and harmonic count);
* **features**: the transmissibility features of those runs' 500 m windows, next to the study's
  binned PSD of the same windows (the reference);
* **training**: the three depths with ``recipe=learning`` and ``trainer=diagnosis`` on a
  synthetic dataset of the diagnosis dataset's size (3456 train / 1152 validation windows of
  20 x 42), target <= 120 s for the three together on 2 cores.

Writes ``benchmarks/results/bench_diagnosis.json``. ``--quick`` shortens the track and the
training data.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from damperml.channels import CHANNELS
from damperml.io import atomic_write_text, compose_config
from damperml.ml import models
from damperml.ml.features import FeatureConfig, run_features
from damperml.runs import RunRecord
from damperml.scenarios import scenarios_from_config
from damperml.sim.irregularity import TrackIrregularities
from damperml.sim.simulation import simulate_batch
from damperml.sim.track import TrackLayout
from damperml.sim.vehicle import CoachModel

RESULTS = Path(__file__).resolve().parent / "results"


def cfg(*overrides: str):
    return compose_config(*overrides)


def simulate(c, wavelength_min_m: float, track_m: float):
    irr_cfg = OmegaConf.to_container(c.irregularity, resolve=True)
    irr_cfg["wavelength_min_m"] = wavelength_min_m
    irr = TrackIrregularities.from_config(irr_cfg, seed=0)
    layout = TrackLayout.from_config(OmegaConf.to_container(c.track, resolve=True))
    coach = CoachModel.from_config(OmegaConf.to_container(c.vehicle, resolve=True))
    faults = [s.fractions() for s in scenarios_from_config(c.scenarios).values()]
    t0 = time.perf_counter()
    runs = simulate_batch(coach, layout, irr, 120.0, faults, fs_hz=200.0, s_end_m=track_m,
                          sensor_noise=0.05, rng=0)
    return time.perf_counter() - t0, runs


def records(runs, sections):
    """In-memory run records (the benchmark times features, not file reading)."""
    out = []
    for k, r in enumerate(runs):
        meta = {"run_id": f"r{k}", "campaign": "bench", "scenario": f"Sc{k + 1}", "category": 0,
                "damper_fractions": [1.0] * 8, "speed_kmh": 120.0, "seed": 0, "fs_hz": 200.0,
                "sections": sections}
        out.append(RunRecord(time_s=r.time_s, distance_m=r.distance_m, acc=r.acc,
                             channels=CHANNELS, extra={}, meta=meta, content_hash="bench",
                             path=None))
    return out


def time_features(recs, features_cfg) -> tuple[float, int]:
    t0 = time.perf_counter()
    n = sum(run_features(r, features_cfg)[0].shape[0] for r in recs)
    return time.perf_counter() - t0, n


def time_training(n_train: int, n_val: int, shape=(20, 42)) -> dict:
    rng = np.random.default_rng(0)

    class Samples:
        def __init__(self, n):
            y = rng.integers(0, 5, n)
            x = rng.standard_normal((n, *shape)).astype(np.float32)
            x[:, :, :8] += y[:, None, None] * 0.3  # a learnable signal
            self.X, self.table = x, pd.DataFrame({"category": y})
            self.version = "bench"

        def __len__(self):
            return len(self.X)

    train, val = Samples(n_train), Samples(n_val)
    out = {}
    for name in ("mlp1", "mlp2", "mlp3"):
        c = cfg("experiment=diagnosis", f"model={name}")
        clf = models.build_classifier(c.model, shape)
        t0 = time.perf_counter()
        clf.fit(train, val, settings=models.FitSettings.from_config(c.trainer))
        out[name] = {"wall_s": time.perf_counter() - t0,
                     "epochs": len(clf.history)}
    out["total_s"] = sum(v["wall_s"] for v in out.values())
    out["target_total_s"] = 120.0
    return out


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--track-m", type=float, default=None)
    args = ap.parse_args()
    track_m = args.track_m or (1500.0 if args.quick else 4000.0)
    c = cfg("experiment=diagnosis")
    sim = {}
    for lam in (5.0, 1.0):
        wall, runs = simulate(c, lam, track_m)
        sim[f"{lam:g}m"] = {"wall_s": wall, "runs": len(runs),
                            "runs_per_s": len(runs) / wall, "track_m": track_m}
    sections = [[1, 0.0, track_m]]
    recs = records(runs, sections)
    tr_cfg = FeatureConfig.from_mapping(OmegaConf.to_container(c.features, resolve=True))
    psd_cfg = FeatureConfig.from_mapping(OmegaConf.to_container(
        cfg("features=extended").features, resolve=True))
    t_tr, n_tr = time_features(recs, tr_cfg)
    t_psd, n_psd = time_features(recs, psd_cfg)
    n_train, n_val = (800, 300) if args.quick else (3456, 1152)
    result = {
        "machine": {"cpus": os.cpu_count(), "load_avg": os.getloadavg()},
        "campaign": sim,
        "campaign_cost_ratio_1m_over_5m": sim["1m"]["wall_s"] / sim["5m"]["wall_s"],
        "features": {"transmissibility_s": t_tr, "study_psd_s": t_psd, "windows": n_tr,
                     "transmissibility_ms_per_window": 1e3 * t_tr / max(n_tr, 1),
                     "study_psd_ms_per_window": 1e3 * t_psd / max(n_psd, 1)},
        "training": {"n_train": n_train, "n_val": n_val, **time_training(n_train, n_val)},
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    atomic_write_text(RESULTS / "bench_diagnosis.json", json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
