"""Benchmark of the coach simulator.

Reports and writes to ``benchmarks/results/bench_simulation.json``, for both contact models side
by side in one run (``vehicle=manchester_coach``: linear; ``manchester_coach_profile``: real
profiles), so the shared machine's load affects both alike:

* wall time and peak memory (process peak RSS) of the default dataset: Sc1-Sc8 at 100 and
  160 km/h over the whole 7725 m Zmigrod track, one irregularity realisation; with the study's
  scheme (``conf/simulate/study.yaml``: etd3_pec at 5 substeps) and the one before it (etd2 at 8)
  in one process and in two (one per speed); and ``damperml-simulate``'s own run of it
  (``simulate_campaign``, 2 workers, files written to a temporary root);
* the share of a step spent in the contact law, timed alone in a compiled loop like the step
  loop's on the wheelset inputs of a run, against the whole step;
* speed-up over ``scipy.integrate.solve_ivp`` (Radau) on the same equations and segment (a
  curve with flange contact and a faulty damper), with the accuracy of both against a tight
  Radau solution, so the comparison is at (at least) equal accuracy;
* (linear contact) how the wall time grows with track length and with the number of runs per
  batch, and what irregularities down to 1 m and 0.5 m wavelength cost (more
  harmonics, a finer input grid) against the study's 5 m.

Usage: ``.venv/bin/python benchmarks/bench_simulation.py [--quick]``. The machine is shared
with other jobs: timings vary by tens of percent from run to run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from numba import njit

from damperml.scenarios import scenarios_from_config
from damperml.sim.contact import profile_wheelset_contact, wheelset_contact
from damperml.sim.irregularity import TrackIrregularities
from damperml.sim.simulation import (
    input_grid_m,
    reference_solve_ivp,
    simulate,
    simulate_batch,
)
from damperml.sim.track import load_track
from damperml.sim.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parents[1]

VEHICLES = {"linear": "manchester_coach", "profile": "manchester_coach_profile"}
"""Contact model -> vehicle entry (conf/vehicle/)."""


def _fractions():
    with open(ROOT / "conf" / "scenarios" / "study.yaml") as fh:
        scen = scenarios_from_config(yaml.safe_load(fh))
    return list(scen), [s.fractions() for s in scen.values()]


with open(ROOT / "conf" / "simulate" / "study.yaml") as _fh:
    _STUDY = yaml.safe_load(_fh)
SCHEMES = {"study": {"integrator": _STUDY["integrator"], "substeps": int(_STUDY["substeps"])},
           "before": {"integrator": "etd2", "substeps": 8}}
"""The study's integrator (conf/simulate/study.yaml) and the scheme before it, timed side by
side."""


def _one_speed(speed: float, vehicle: str, scheme: dict) -> tuple[float, float]:
    """Worker: simulate the 8 scenarios at one speed; return (wall, cpu) seconds."""
    model, track, irr = load_vehicle(vehicle), load_track("zmigrod"), TrackIrregularities(seed=0)
    names, fracs = _fractions()
    w0, c0 = time.perf_counter(), time.process_time()
    simulate_batch(model, track, irr, speed, fracs, run_names=names, **scheme)
    return time.perf_counter() - w0, time.process_time() - c0


def _dataset(model, vehicle: str, track, irr, names, fracs, scheme: dict) -> dict:
    """The default dataset in one process and in two (one per speed), with one scheme."""
    from concurrent.futures import ProcessPoolExecutor

    t0, c0 = time.perf_counter(), time.process_time()
    per_speed = {}
    for speed in (100.0, 160.0):
        t1 = time.perf_counter()
        runs = simulate_batch(model, track, irr, speed, fracs, run_names=names, **scheme)
        per_speed[str(speed)] = time.perf_counter() - t1
        n_samples = len(runs[0].time_s)
        del runs
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t1 = time.perf_counter()
    with ProcessPoolExecutor(2) as pool:
        par = list(pool.map(_one_speed, (100.0, 160.0), (vehicle, vehicle), (scheme, scheme)))
    wall_par = time.perf_counter() - t1
    member_steps = sum(8 * (track.length_m / (v / 3.6)) * 200.0 * scheme["substeps"]
                       for v in (100.0, 160.0))
    return {"vehicle": vehicle, **scheme, "runs": 16, "track_m": track.length_m, "wall_s": wall,
            "cpu_s": cpu, "wall_s_per_speed": per_speed, "wall_s_two_processes": wall_par,
            "worker_wall_cpu_s": par, "peak_rss_MB": peak_mb,
            "us_per_member_step": 1e6 * wall / member_steps,
            "cpu_us_per_member_step": 1e6 * cpu / member_steps,
            "samples_per_run_160kmh": n_samples, "target_wall_s": 10.0,
            "load_average_after": os.getloadavg()}


def _campaign(vehicle: str) -> dict:
    """``damperml-simulate vehicle=<vehicle>`` on the study's defaults (16 runs, 2 workers,
    the app's task split), into a temporary root: what a user waits for, files included."""
    from damperml.apps.simulate import simulate_campaign
    from damperml.io import compose_config

    with tempfile.TemporaryDirectory(dir=ROOT / "data") as root:
        cfg = compose_config(f"paths.root_dir={root}", f"vehicle={vehicle}",
                             "simulate.n_jobs=2")
        t1 = time.perf_counter()
        paths = simulate_campaign(cfg)
        wall = time.perf_counter() - t1
        size_mb = sum(p.stat().st_size for p in paths) / 2**20
    return {"command": f"damperml-simulate vehicle={vehicle} simulate.n_jobs=2", "runs": len(paths),
            "wall_s": wall, "files_MB": size_mb, "target_wall_s": 10.0,
            "integrator": cfg.simulate.integrator, "substeps": int(cfg.simulate.substeps)}


@njit(fastmath=True)
def _linear_contact_loop(law, inp, out):  # pragma: no cover
    """The linear contact law alone, wheelset by wheelset over recorded inputs, compiled as the
    step loop is (fastmath): ``inp`` (n, 4, 7) = y_r, vy_r, psi, dpsi, kappa, Q_L, Q_R per
    wheelset; out (n, 4) receives a force so that nothing is optimised away."""
    for k in range(inp.shape[0]):
        for i in range(4):
            res = wheelset_contact(inp[k, i, 0], inp[k, i, 1], inp[k, i, 2], inp[k, i, 3],
                                   inp[k, i, 4], inp[k, i, 5], inp[k, i, 6], law)
            out[k, i] = res[5] + res[6] + res[9] + res[10]


@njit(fastmath=True)
def _profile_contact_loop(law, inp, out):  # pragma: no cover
    """As :func:`_linear_contact_loop` for the real-profile contact (inlined, as in the step
    loop)."""
    rows = np.zeros((2, 2, 12))
    normal = np.zeros((2, 4))
    det = np.zeros((4, 2, 8))
    for k in range(inp.shape[0]):
        for i in range(4):
            fy, _ = profile_wheelset_contact(inp[k, i, 0], inp[k, i, 1], inp[k, i, 2],
                                             inp[k, i, 3], inp[k, i, 4], inp[k, i, 5],
                                             inp[k, i, 6], law, det, i, rows, normal)
            out[k, i] = fy


def _contact_law_share(model, track, irr, cpu_us_per_member_step: float, scheme: dict) -> dict:
    """Time the contact law alone on the wheelset inputs of a 500 m run at 160 km/h recorded
    at 1600 Hz, against the dataset's whole step (CPU time). Evaluations per step and
    wheelset: 2 for etd2 and etd3 (predictor and corrector), ``1 + 1 / substeps`` for
    etd3_pec (one a step, one more at each output sample)."""
    from damperml.sim import simulation as sim
    from damperml.sim.vehicle import N_INPUT

    v = 160.0 / 3.6
    seg = {"s_start_m": 1000.0, "s_end_m": 1500.0}
    run = simulate(model, track, irr, 160.0, keep_states=True, fs_hz=1600.0, substeps=1, **seg)
    W = sim.InputProfile(model, track, irr, v, seg["s_start_m"], seg["s_end_m"])(run.distance_m)[0]
    X = run.states
    iy, ivy, ip, ivp = sim._index_arrays()
    it, ik = sim._TRACK_Y_INPUTS, sim._CURVATURE_INPUTS
    q0, qx, qw = model.wheel_load_matrices()
    q = q0 + X @ qx.T + W @ qw.T
    inp = np.stack([X[:, iy] - W[:, it], X[:, ivy] - W[:, [N_INPUT + j for j in it]], X[:, ip],
                    X[:, ivp], W[:, ik], q[:, 0::2], q[:, 1::2]], axis=2)
    inp = np.ascontiguousarray(inp)
    law = sim._contact_law(model, v)
    loop = _linear_contact_loop if model.profile_contact is None else _profile_contact_loop
    out = np.zeros((inp.shape[0], 4))
    loop(law, inp[:10], out[:10])  # compile
    best = np.inf
    for _ in range(5):
        c1 = time.process_time()
        loop(law, inp, out)
        best = min(best, time.process_time() - c1)
    per_wheelset_ns = 1e9 * best / (4 * inp.shape[0])
    per_step = 4 * (1 + 1 / scheme["substeps"] if scheme["integrator"] == "etd3_pec" else 2)
    per_step_us = per_step * per_wheelset_ns / 1e3
    return {"cpu_ns_per_wheelset_evaluation": per_wheelset_ns, **scheme,
            "evaluations_per_step": per_step, "cpu_us_per_step_in_contact": per_step_us,
            "cpu_us_per_member_step": cpu_us_per_member_step,
            "share_of_step": per_step_us / cpu_us_per_member_step,
            "note": "the contact law alone (no wheel loads, bump stops or propagation) in a "
                    "compiled fastmath loop like the step loop's, on the wheelset inputs of a "
                    "160 km/h run at the integrator's step, best of 5, CPU time; the step: the "
                    "dataset's CPU time per run and integrator step (everything)"}


def _speedup(model, track, irr, quick: bool, label: str) -> dict:
    """Speed-up over solve_ivp (Radau) on the same equations at equal accuracy."""
    # curve entry: tangent, transition (flange contact begins), circular curve; irregularities
    seg = {"s_start_m": 100.0, "s_end_m": 130.0 if quick else 250.0}
    fault = {"1L": 0.1}
    t1 = time.perf_counter()
    _, x_tight = reference_solve_ivp(model, track, irr, 160.0, fault, rtol=1e-8, atol=1e-10, **seg)
    t_tight = time.perf_counter() - t1
    scale = np.abs(x_tight).max(axis=0) + 1e-12
    ours_rows = []
    for integrator, subs in (("etd2", (5, 8, 10, 20)), ("etd3", (3, 4, 5, 8)),
                             ("etd3_pec", (4, 5, 6, 8))):
        for sub in subs:
            t1 = time.perf_counter()
            ours = simulate(model, track, irr, 160.0, fault, keep_states=True, substeps=sub,
                            integrator=integrator, **seg)
            t_ours = time.perf_counter() - t1
            err = float((np.abs(ours.states - x_tight).max(axis=0) / scale).max())
            ours_rows.append({"integrator": integrator, "substeps": sub, "wall_s": t_ours,
                              "max_rel_error": err})
            print(f"[{label}] ours, {integrator} at {sub} substeps: {t_ours:.3f} s, error "
                  f"{err:.2e}")
    ref_rows = []
    for rtol in (1e-2, 1e-3, 1e-4, 1e-5):
        t1 = time.perf_counter()
        _, x_ref = reference_solve_ivp(model, track, irr, 160.0, fault, rtol=rtol,
                                       atol=rtol * 1e-2, **seg)
        t_ref = time.perf_counter() - t1
        err = float((np.abs(x_ref - x_tight).max(axis=0) / scale).max())
        ref_rows.append({"rtol": rtol, "wall_s": t_ref, "max_rel_error": err})
        print(f"[{label}] solve_ivp Radau rtol={rtol:g}: {t_ref:.2f} s, error {err:.2e}")
    pairs = []
    for row in ours_rows:
        # the cheapest reference at least as accurate as ours (else the most accurate one)
        ok = [r for r in ref_rows if r["max_rel_error"] <= row["max_rel_error"]]
        ref = (min(ok, key=lambda r: r["wall_s"]) if ok
               else min(ref_rows, key=lambda r: r["max_rel_error"]))
        pairs.append({"integrator": row["integrator"], "substeps": row["substeps"],
                      "reference_rtol": ref["rtol"], "speedup": ref["wall_s"] / row["wall_s"]})
        print(f"[{label}] speed-up at equal accuracy ({row['integrator']} at {row['substeps']} "
              f"substeps vs Radau rtol {ref['rtol']:g}): {ref['wall_s'] / row['wall_s']:.0f}x")
    return {"segment": seg, "speed_kmh": 160.0, "fault": fault,
            "flange_contact": bool(ours.extra["flange_contact"].any()),
            "error_measure": "max over states of max|x - x_tight| / max|x_tight|",
            "reference_tight": {"rtol": 1e-8, "wall_s": t_tight},
            "ours": ours_rows, "references": ref_rows, "equal_accuracy": pairs,
            "target_speedup": 100.0}


def _fit_linear(x, y):
    x, y = np.asarray(x, float), np.asarray(y, float)
    slope, intercept = np.polyfit(x, y, 1)
    resid = y - (slope * x + intercept)
    r2 = 1 - resid.var() / y.var()
    return float(slope), float(intercept), float(r2)


def main() -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter scaling and reference runs")
    parser.add_argument("--contact-only", action="store_true",
                        help="only the dataset, contact share and solve_ivp comparison of both "
                             "contact models (no scaling and excitation-band sections)")
    args = parser.parse_args()
    track = load_track("zmigrod")
    irr = TrackIrregularities(seed=0)
    names, fracs = _fractions()
    out: dict = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                             "load_average_at_start": os.getloadavg(),
                             "note": "2-core machine shared with other jobs; timings vary"},
                 "contact_models": VEHICLES}
    for contact_model, vehicle in VEHICLES.items():
        model = load_vehicle(vehicle)
        # warm-up: numba compile (cached on disk afterwards), contact tables
        simulate(model, track, irr, 100.0, s_end_m=10.0)
        res = {}
        # 1. default dataset -----------------------------------------------------------------
        for key, scheme in (("default_dataset_before", SCHEMES["before"]),
                            ("default_dataset", SCHEMES["study"])):
            res[key] = d = _dataset(model, vehicle, track, irr, names, fracs, scheme)
            print(f"[{contact_model}] default dataset (16 runs x 7725 m), {scheme['integrator']} "
                  f"at {scheme['substeps']} substeps: {d['wall_s']:.1f} s wall "
                  f"({d['cpu_s']:.1f} s CPU) in one process, {d['wall_s_two_processes']:.1f} s "
                  f"on two processes, one per speed (target 10 s); "
                  f"{d['us_per_member_step']:.2f} us per run and step; peak RSS "
                  f"{d['peak_rss_MB']:.0f} MB")
        res["campaign"] = c = _campaign(vehicle)
        print(f"[{contact_model}] {c['command']}: {c['wall_s']:.1f} s for {c['runs']} runs "
              f"({c['integrator']} at {c['substeps']} substeps, {c['files_MB']:.0f} MB of files; "
              "target 10 s)")
        res["contact_law"] = f = _contact_law_share(model, track, irr,
                                                    d["cpu_us_per_member_step"],
                                                    SCHEMES["study"])
        print(f"[{contact_model}] contact law alone: {f['cpu_ns_per_wheelset_evaluation']:.0f} "
              f"ns CPU per wheelset, {f['evaluations_per_step']:g} per step: "
              f"{f['cpu_us_per_step_in_contact']:.2f} us, "
              f"{100 * f['share_of_step']:.0f} % of a step's {d['cpu_us_per_member_step']:.2f} "
              "us CPU (everything)")
        # 2. speed-up over solve_ivp -----------------------------------------------------------
        res["speedup"] = _speedup(model, track, irr, args.quick, contact_model)
        out[contact_model] = res
    # the contact's share of a step: the profile run's extra CPU per run and step over the
    # linear run's is the profile contact's extra cost; with the linear contact's own
    # evaluation (timed alone, above) it bounds the profile contact's share from below
    lin_d, pro_d = out["linear"]["default_dataset"], out["profile"]["default_dataset"]
    extra = pro_d["cpu_us_per_member_step"] - lin_d["cpu_us_per_member_step"]
    out["contact_share"] = {
        "profile_extra_cpu_us_per_member_step": extra,
        "profile_over_linear_cpu": (pro_d["cpu_us_per_member_step"]
                                    / lin_d["cpu_us_per_member_step"]),
        "profile_contact_share_at_least": extra / pro_d["cpu_us_per_member_step"]}
    print(f"profile contact: +{extra:.2f} us CPU per run and step over the linear contact "
          f"({pro_d['cpu_us_per_member_step'] / lin_d['cpu_us_per_member_step']:.2f}x): at "
          f"least {100 * extra / pro_d['cpu_us_per_member_step']:.0f} % of its step is contact")
    # the linear model's numbers also at the top level
    out["default_dataset"] = out["linear"]["default_dataset"]
    out["speedup"] = out["linear"]["speedup"]
    model = load_vehicle(VEHICLES["linear"])
    if args.contact_only:
        return _write(out)

    # 3. scaling -----------------------------------------------------------------------------
    lengths = [250.0, 500.0, 1000.0] if args.quick else [500.0, 1000.0, 2000.0, 4000.0]
    times = []
    for length in lengths:  # best of 2 (shared machine)
        best = np.inf
        for _ in range(2):
            t1 = time.perf_counter()
            simulate_batch(model, track, irr, 160.0, fracs, s_end_m=length)
            best = min(best, time.perf_counter() - t1)
        times.append(best)
    slope, icpt, r2 = _fit_linear(lengths, times)
    out["scaling_length"] = {"runs": 8, "speed_kmh": 160.0, "length_m": lengths, "wall_s": times,
                             "fit_s_per_km": slope * 1000, "fit_intercept_s": icpt, "r2": r2}
    print(f"length scaling (8 runs, 160 km/h): {dict(zip(lengths, np.round(times, 2)))}; "
          f"{slope * 1000:.2f} s/km + {icpt:.2f} s, R^2 = {r2:.4f}")
    counts = [1, 2, 4, 8]
    times_n = []
    for n in counts:
        best = np.inf
        for _ in range(2):
            t1 = time.perf_counter()
            simulate_batch(model, track, irr, 160.0, fracs[:n], s_end_m=1000.0)
            best = min(best, time.perf_counter() - t1)
        times_n.append(best)
    slope_n, icpt_n, r2_n = _fit_linear(counts, times_n)
    out["scaling_runs"] = {"length_m": 1000.0, "runs": counts, "wall_s": times_n,
                           "fit_s_per_run": slope_n, "fit_intercept_s": icpt_n, "r2": r2_n}
    print(f"runs scaling (1000 m): {dict(zip(counts, np.round(times_n, 2)))}; "
          f"{slope_n:.2f} s/run + {icpt_n:.2f} s")

    # 4. excitation band --------------------------------------------------------------------
    band_rows = []
    for wavelength_min in (5.0, 1.0, 0.5):
        irr_band = TrackIrregularities(seed=0, wavelength_min_m=wavelength_min)
        best = np.inf
        for _ in range(2):
            t1 = time.perf_counter()
            simulate_batch(model, track, irr_band, 160.0, fracs, s_end_m=1000.0)
            best = min(best, time.perf_counter() - t1)
        band_rows.append({"wavelength_min_m": wavelength_min, "n_harmonics": irr_band.n_harmonics,
                          "input_grid_m": input_grid_m(wavelength_min), "wall_s": best})
        print(f"irregularities down to {wavelength_min:g} m ({irr_band.n_harmonics} harmonics, "
              f"grid {input_grid_m(wavelength_min):g} m): {best:.2f} s for 8 runs x 1000 m")
    out["excitation_band"] = {"runs": 8, "length_m": 1000.0, "speed_kmh": 160.0,
                              "rows": band_rows}

    return _write(out)


def _write(out: dict) -> dict:
    """Write the results JSON atomically and return them."""
    res_dir = ROOT / "benchmarks" / "results"
    res_dir.mkdir(parents=True, exist_ok=True)
    target = res_dir / "bench_simulation.json"
    with tempfile.NamedTemporaryFile("w", dir=res_dir, delete=False, suffix=".tmp") as fh:
        json.dump(out, fh, indent=2)
        tmp = fh.name
    os.replace(tmp, target)
    print(f"wrote {target}")
    return out


if __name__ == "__main__":
    main()
