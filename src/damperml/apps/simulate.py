"""``damperml-simulate``: simulate the coach over a track for a set of fault scenarios.

One file per run under ``${paths.raw_dir}/<simulate.campaign>/<run_id>.npz`` (format:
:func:`damperml.runs.write_run`). Runs are grouped into batches that share a time grid and an
irregularity realisation (all scenarios of one seed and speed) and integrated together by
:func:`damperml.sim.simulation.simulate_batch`; batches go in parallel over ``simulate.n_jobs``
processes. A run whose file exists with the same input hash is skipped, so an interrupted
command resumes where it stopped; writes are atomic, so it leaves no partial file. Shards of
one campaign (``damperml-simulate -m 'simulate.seeds=[0,1],[2,3]' hydra/launcher=joblib``, or
``submitit_slurm`` on a cluster) write the same directory side by side: each removes only the
leftover temporary files of its own runs.

Ctrl-C (SIGINT, to the process or its group) and SIGTERM stop the command within a second or
two: the finished run files are kept, the batches that were running are abandoned (their
workers are stopped and their temporary files removed), and one line says what was kept and
how to resume. Workers also die with the parent if it is killed outright (``PR_SET_PDEATHSIG``
on Linux). Temporary files of writers killed earlier are removed when the next command starts.

The excitation is the ``irregularity`` group with the keys of ``simulate.irregularity``
replaced (:func:`campaign_irregularity`), so a ``simulate`` entry carries everything that
defines its data: ``simulate=extended`` synthesises irregularities down to 1 m wavelength,
``simulate=study`` keeps the study's 5 m. The input hash covers the excitation, so runs with
another band are never taken for done.

Examples
--------
``damperml-simulate`` (the study's 16 runs), ``damperml-simulate simulate.seeds=[0,1]
simulate.scenarios=[Sc1,Sc4] simulate.speeds_kmh=[120]``, ``damperml-simulate
simulate=extended``.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import logging
import multiprocessing
import os
import signal
import sys
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

import damperml
from damperml.apps import CONF_DIR
from damperml.apps.interrupts import HANDLED_SIGNALS, Interrupted, handle_interrupts
from damperml.apps.usage import APP_GROUPS, register_usage_resolver
from damperml.channels import SensorLayout
from damperml.config_keys import check_groups
from damperml.io import remove_stale_temp_files
from damperml.migrations import inputs_v1
from damperml.runs import HASH_SCHEMA, read_run_meta, run_input_hash, write_run
from damperml.scenarios import Scenario, scenarios_from_config
from damperml.schema import IRREGULARITY, SIMULATE, VEHICLE, validate
from damperml.sim.contact import contact_input_digest
from damperml.sim.irregularity import load_irregularities
from damperml.sim.simulation import INTEGRATORS, critical_speed_kmh, simulate_batch
from damperml.sim.track import load_track
from damperml.sim.vehicle import CoachModel

register_usage_resolver()  # for --help (conf/hydra/default.yaml)

__all__ = [
    "RunSpec",
    "campaign_irregularity",
    "check_below_critical_speed",
    "check_nyquist",
    "check_simulate_keys",
    "main",
    "plan_runs",
    "simulate_and_write_batch",
    "simulate_campaign",
]

log = logging.getLogger(__name__)

STOP_POLL_S = 0.1
"""Interval [s] at which the parent checks for a stop request while batches run."""

WORKER_STOP_GRACE_S = 1.0
"""Time [s] a worker gets to exit after SIGTERM before it is killed (interrupted campaign)."""

SIMULATE_KEYS = SIMULATE
"""Schema of the ``simulate`` group (``conf/simulate/study.yaml``; :data:`damperml.schema.SIMULATE`,
a mapping of its keys); anything else is a typo that would be silently ignored
(``sensor_nosie``)."""

IRREGULARITY_SCHEMA = IRREGULARITY
"""Schema of the ``irregularity`` group (:data:`damperml.schema.IRREGULARITY`), checked when
the app starts: :meth:`TrackIrregularities.from_config
<damperml.sim.irregularity.TrackIrregularities.from_config>` checks it too, but only inside a
worker, after other batches ran."""

SIMULATED_META: tuple[str, ...] = ("s_start_m", "s_end_m", "substeps", "integrator",
                                   "critical_speed_kmh")
"""Entries of :attr:`RunResult.meta` a run file adds to its planned meta."""


@dataclass
class RunSpec:
    """One run to simulate: a scenario at a speed on one irregularity seed."""

    run_id: str
    scenario: Scenario
    speed_kmh: float
    seed: int
    payload_kg: float
    input_hash: str
    path: Path
    meta: dict = field(default_factory=dict)
    member: int = 0
    """Place in the planned (seed, speed) batch: where its sensor noise sits in the batch's
    noise stream (:func:`batch_noise`), whichever runs it is simulated with."""
    legacy_hash: str | None = None
    """The input hash a file written under hash schema 1 holds for these inputs (None when
    schema 1 could not express them; :mod:`damperml.migrations`)."""


def check_simulate_keys(cfg: DictConfig) -> None:
    """Raise ValueError naming any key of the groups simulate reads that the code does not read.

    Hydra accepts ``+simulate.sensor_nosie={std_ms2: 0.05}`` (its own hint suggests the
    ``+``); the campaign would then run without the noise that was asked for. The groups are
    :data:`damperml.apps.usage.APP_GROUPS` ``["simulate"]``, checked by
    :func:`damperml.config_keys.check_groups`.
    """
    check_groups(cfg, APP_GROUPS["simulate"])


def campaign_irregularity(cfg: DictConfig) -> dict:
    """The campaign's excitation: ``cfg.irregularity`` with ``cfg.simulate.irregularity`` applied.

    Every key of ``simulate.irregularity`` that is not null replaces the group's value
    (``simulate=extended``: ``wavelength_min_m: 1.0``).

    Parameters
    ----------
    cfg : DictConfig
        The composed root config.

    Returns
    -------
    dict
        A plain ``irregularity`` config (``spectrum``, ``harmonics_per_decade``,
        ``wavelength_min_m``, ...), what the input hash and the worker's synthesis use.

    Raises
    ------
    ValueError
        ``simulate.irregularity`` names a key the synthesis does not know.
    """
    base = OmegaConf.to_container(cfg.irregularity, resolve=True)
    node = cfg.simulate.get("irregularity")
    replaced = {} if node is None else OmegaConf.to_container(node, resolve=True)
    validate(replaced, SIMULATE["irregularity"], "simulate.irregularity")
    return {**base, **{k: v for k, v in replaced.items() if v is not None}}


def _speeds_for_seed(sim_cfg: DictConfig, seed: int) -> list[float]:
    """Speeds [km/h] run on one seed: the fixed list or draws from ``speed_sampling``."""
    if sim_cfg.speed_sampling is not None:
        lo, hi = (float(v) for v in sim_cfg.speed_sampling.range_kmh)
        n = int(sim_cfg.speed_sampling.per_seed)
        if not 0 < lo < hi:
            raise ValueError(f"simulate.speed_sampling.range_kmh = {[lo, hi]} must satisfy 0 < lo < hi")
        # Own stream per seed, so adding seeds never changes the speeds of existing ones.
        rng = np.random.default_rng([seed, 0x5EED])
        return [round(float(v), 1) for v in rng.uniform(lo, hi, n)]
    speeds = [float(v) for v in sim_cfg.speeds_kmh]
    if not speeds:
        raise ValueError("simulate.speeds_kmh is empty: no run to simulate (give at least one "
                         "speed, or simulate.speed_sampling)")
    for v in speeds:
        if not v > 0:
            raise ValueError(f"simulate.speeds_kmh contains {v!r}; speeds must be > 0 km/h")
    return speeds


def plan_runs(cfg: DictConfig) -> list[list[RunSpec]]:
    """Expand the config into batches of runs.

    Parameters
    ----------
    cfg : DictConfig
        The composed root config.

    Returns
    -------
    list of list of RunSpec
        One inner list per (seed, speed) batch, sharing time grid and irregularities.

    Raises
    ------
    ValueError
        Unknown key or scenario name, an empty seed, speed or scenario list, a non-positive speed,
        or ``fs_hz`` too low for the feature band (:func:`check_nyquist`).
    """
    sim = cfg.simulate
    check_simulate_keys(cfg)
    all_scenarios = scenarios_from_config(OmegaConf.to_container(cfg.scenarios, resolve=True))
    names = list(all_scenarios) if sim.scenarios is None else [str(n) for n in sim.scenarios]
    unknown = [n for n in names if n not in all_scenarios]
    if unknown:
        raise ValueError(f"simulate.scenarios: unknown scenario(s) {unknown}; known: {list(all_scenarios)}")
    if not names:
        raise ValueError("simulate.scenarios is empty: no run to simulate (null = every "
                         f"scenario {list(all_scenarios)})")
    seeds = [int(s) for s in sim.seeds]
    if not seeds:
        raise ValueError("simulate.seeds is empty")
    if sim.s_end_m is not None and not float(sim.s_end_m) > float(sim.s_start_m):
        raise ValueError(f"simulate.s_end_m = {sim.s_end_m!r}: must be > simulate.s_start_m = "
                         f"{sim.s_start_m!r} [m] (null: the whole track)")
    check_nyquist(cfg)
    irregularity = campaign_irregularity(cfg)
    common = {
        "track": OmegaConf.to_container(cfg.track, resolve=True),
        "irregularity": irregularity,
        "vehicle": OmegaConf.to_container(cfg.vehicle, resolve=True),
        "fs_hz": float(sim.fs_hz),
        "s_start_m": float(sim.s_start_m),
        "s_end_m": None if sim.s_end_m is None else float(sim.s_end_m),
        "sensor_noise": OmegaConf.to_container(sim.sensor_noise) if sim.sensor_noise else None,
        "substeps": int(sim.substeps),
        "damperml_version": damperml.__version__,
    }
    integrator = str(sim.integrator)
    if integrator not in INTEGRATORS:
        raise ValueError(f"simulate.integrator = {integrator!r}; expected one of {INTEGRATORS}")
    common["integrator"] = integrator
    common["hash_schema"] = HASH_SCHEMA
    sensors = SensorLayout.from_config(common["vehicle"]["sensors"]).to_meta()
    contact_digest = contact_input_digest(common["vehicle"])  # profile files' bytes
    if contact_digest is not None:
        common["contact_input_sha256"] = contact_digest
    out_dir = Path(cfg.paths.raw_dir) / str(sim.campaign)
    contact_outputs = sim.contact_outputs
    if not isinstance(contact_outputs, bool):
        raise ValueError(f"simulate.contact_outputs = {contact_outputs!r}; expected true or false")
    batches = []
    for seed in seeds:
        for speed in _speeds_for_seed(sim, seed):
            payload = float(sim.payload_kg)
            if not payload >= 0:
                raise ValueError(f"simulate.payload_kg = {payload!r} must be >= 0 [kg]")
            if sim.payload_variation:
                extra = float(sim.payload_variation.max_kg)
                if not extra >= 0:
                    raise ValueError(f"simulate.payload_variation.max_kg = {extra!r} must be >= 0")
                # Own stream per (seed, speed): reproducible and independent of the run order.
                rng = np.random.default_rng([seed, round(speed * 10), 0xB0D7])
                payload = round(payload + float(rng.uniform(0.0, extra)), 1)
            batch = []
            for name in names:
                sc = all_scenarios[name]
                fractions = sc.fractions()
                others = sc.component_faults().others  # beyond the study's dampers
                inputs = dict(common, scenario=name, damper_fractions=list(fractions),
                              speed_kmh=speed, seed=seed, payload_kg=payload)
                if others:
                    inputs["component_faults"] = others
                h = run_input_hash(inputs)
                old = inputs_v1(inputs)
                run_id = f"{name}_v{speed:g}_seed{seed}" + (f"_p{payload:g}kg" if payload else "")
                meta = {
                    "run_id": run_id,
                    "campaign": str(sim.campaign),
                    "scenario": name,
                    "category": sc.category,
                    "damper_fractions": fractions.as_dict(),
                    **({"component_faults": others} if others else {}),
                    "speed_kmh": speed,
                    "seed": seed,
                    "payload_kg": payload,
                    "track": str(cfg.track.get("name", "track")),
                    "irregularity": str(irregularity.get("name")
                                        or irregularity.get("spectrum", {}).get("name", "")),
                    "wavelength_min_m": float(irregularity["wavelength_min_m"]),
                    "wavelength_max_m": float(irregularity["wavelength_max_m"]),
                    "fs_hz": float(sim.fs_hz),
                    "sensor_noise": common["sensor_noise"],
                    "input_hash": h,
                    "hash_schema": HASH_SCHEMA,
                    "sensors": sensors,
                    "damperml_version": damperml.__version__,
                    # what the file holds, not an input: the same run either way
                    "contact_outputs": contact_outputs,
                }
                batch.append(RunSpec(run_id, sc, speed, seed, payload, h,
                                     out_dir / f"{run_id}.npz", meta, member=len(batch),
                                     legacy_hash=None if old is None else run_input_hash(old)))
            batches.append(batch)
    return batches


def check_nyquist(cfg: DictConfig) -> None:
    """Raise ValueError unless ``simulate.fs_hz`` resolves the feature band.

    The features (section 7.1: ``features.bins.count`` bins of ``features.bins.width_hz``,
    0-20.02 Hz for the study) need the Nyquist frequency ``fs_hz / 2`` above the band's top;
    found here, before hours of simulation, rather than by damperml-features.
    """
    fs_hz = float(cfg.simulate.fs_hz)
    if not (np.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"simulate.fs_hz = {cfg.simulate.fs_hz!r} must be > 0 [Hz]")
    bins = (cfg.get("features") or {}).get("bins") or {}
    if bins.get("count") is None or bins.get("width_hz") is None:
        return
    top_hz = int(bins.count) * float(bins.width_hz)
    if not fs_hz / 2 > top_hz:
        raise ValueError(
            f"simulate.fs_hz = {fs_hz:g} Hz gives a Nyquist frequency of {fs_hz / 2:g} Hz, not "
            f"above the feature band's top {top_hz:g} Hz (features.bins: {int(bins.count)} x "
            f"{float(bins.width_hz):g} Hz); use fs_hz > {2 * top_hz:g}"
        )


def check_below_critical_speed(cfg: DictConfig, batches: list[list[RunSpec]]) -> None:
    """Raise ValueError if a planned run's speed reaches its configuration's critical speed.

    The simulation checks it too (results would diverge past hunting), but inside a worker,
    after other batches ran; checking every batch before any starts names all bad runs at
    once. The critical speed depends on the faults and the payload (carbody mass).

    Raises
    ------
    ValueError
        Naming the runs, their speeds and critical speeds [km/h].
    """
    vehicle = validate(OmegaConf.to_container(cfg.vehicle, resolve=True), VEHICLE, "vehicle")
    bad = []
    for batch in batches:
        for spec in batch:
            params = vehicle
            if spec.payload_kg:
                mass = dict(vehicle["mass"])
                mass["carbody_kg"] = float(mass["carbody_kg"]) + spec.payload_kg
                params = {**vehicle, "mass": mass}
            vc = critical_speed_kmh(CoachModel(params, spec.scenario.component_faults(),
                                               checked=True))
            if spec.speed_kmh >= vc:
                bad.append(f"{spec.run_id} ({spec.speed_kmh:g} >= {vc:.1f} km/h)")
    if bad:
        raise ValueError(f"simulate.speeds_kmh: {len(bad)} run(s) at or above the critical "
                         f"(hunting) speed of their configuration, results would diverge: "
                         f"{', '.join(bad)}")


def _is_done(spec: RunSpec, overwrite: bool) -> bool:
    """True if the run file exists with the same input hash; error if its inputs changed.

    ``overwrite`` re-simulates every run, whatever its file holds: the way to replace a file
    damaged after it was written (only its metadata is read here, so damaged signals are
    found by damperml-features, whose message says so).
    """
    if overwrite or not spec.path.exists():
        return False
    try:
        old_meta = read_run_meta(spec.path)
    except (OSError, ValueError) as exc:  # unreadable file: recompute and replace it
        log.warning("run %s: existing file unreadable (%s); recomputing", spec.run_id, exc)
        return False
    old_hash = old_meta.get("input_hash")
    same_v1 = ("hash_schema" not in old_meta and spec.legacy_hash is not None
               and old_hash == spec.legacy_hash)
    if old_hash == spec.input_hash or same_v1:  # schema 1: the same run (damperml.migrations)
        if spec.meta["contact_outputs"] and old_meta.get("contact_outputs", True) is False:
            raise FileExistsError(
                f"run {spec.run_id}: {spec.path} was written without contact outputs "
                "(simulate.contact_outputs=false) and they are asked for now; set "
                "simulate.overwrite=true to add them, or use another simulate.campaign")
        return True
    raise FileExistsError(
        f"run {spec.run_id}: {spec.path} exists with input hash {old_hash}, but the inputs now hash "
        f"to {spec.input_hash}; use another simulate.campaign or set simulate.overwrite=true"
    )


def batch_noise(batch: list[RunSpec], shape: tuple[int, int],
                std_ms2: float) -> Iterator[np.ndarray]:
    """Each run's sensor noise [m/s^2] (white, Gaussian, ``std_ms2``), in the batch's order.

    One stream per (seed, speed) batch, each run's draws at its place in the planned batch
    (``spec.member``), the draws of planned runs missing from ``batch`` skipped: a resumed or
    split batch gives every run the noise the whole batch would have given it (before, a
    resumed batch's first missing run took the first run's draws), and the campaigns written
    before keep theirs, bit for bit. A whole batch skips nothing.

    Raises
    ------
    ValueError
        The runs are not in their planned order.
    """
    first = batch[0]
    gen = np.random.default_rng([first.seed, round(first.speed_kmh * 10), 0x401])
    at = 0  # the member whose draws come next
    for spec in batch:
        if spec.member < at:
            raise ValueError(f"batch_noise: run {spec.run_id} (member {spec.member}) comes "
                             f"after member {at - 1}; the runs must be in their planned order")
        skip = (spec.member - at) * shape[0] * shape[1]
        while skip:
            k = min(skip, 1 << 20)
            gen.standard_normal(k)
            skip -= k
        yield gen.normal(0.0, std_ms2, shape)
        at = spec.member + 1


def worker_tasks(batches: list[list[RunSpec]], n_jobs: int) -> list[list[RunSpec]]:
    """The batches as worker tasks, the longest first (a run's duration goes as 1/speed).

    With fewer than two batches per worker each batch is split into parts of consecutive runs,
    so that the workers finish together (the study's 2 batches on 2 workers: 4 tasks instead
    of 100 km/h's batch alone taking 1.6x as long as 160 km/h's). A part gives its runs the
    same files as the whole batch: the noise does not depend on the batch-mates
    (:func:`batch_noise`), the dynamics not at all (members do not interact)."""
    tasks = batches
    if n_jobs > 1 and 0 < len(batches) < 2 * n_jobs:
        parts = -(-2 * n_jobs // len(batches))
        tasks = [b[i * len(b) // parts:(i + 1) * len(b) // parts]
                 for b in batches for i in range(parts)]
        tasks = [t for t in tasks if t]
    return sorted(tasks, key=lambda t: -len(t) / t[0].speed_kmh)


def simulate_and_write_batch(cfg_yaml: str, batch: list[RunSpec]) -> list[str]:
    """Simulate one batch and write its run files (runs in a worker process).

    Each file's meta is the planned meta (:func:`plan_runs`) plus what only the simulation
    knows: ``s_start_m``, ``s_end_m`` (the last sample's position), ``substeps``,
    ``integrator`` and the configuration's ``critical_speed_kmh``.

    Parameters
    ----------
    cfg_yaml : str
        The composed root config, resolved, as YAML (what a worker process receives).
    batch : list of RunSpec
        Runs sharing seed, speed and payload (one inner list of :func:`plan_runs`).

    Returns
    -------
    list of str
        The run ids written.
    """
    cfg = OmegaConf.create(cfg_yaml)
    sim = cfg.simulate
    first = batch[0]
    layout = load_track(cfg.track)
    irregularities = load_irregularities(campaign_irregularity(cfg), seed=first.seed)
    model = CoachModel.from_config(OmegaConf.to_container(cfg.vehicle, resolve=True))
    noise = float(sim.sensor_noise.std_ms2) if sim.sensor_noise else None
    results = simulate_batch(
        model, layout, irregularities, first.speed_kmh,
        [spec.scenario.component_faults() for spec in batch],
        fs_hz=float(sim.fs_hz), s_start_m=float(sim.s_start_m),
        s_end_m=None if sim.s_end_m is None else float(sim.s_end_m),
        substeps=int(sim.substeps), integrator=str(sim.integrator),
        payload_kg=first.payload_kg, run_names=[spec.run_id for spec in batch],
    )
    sections = [[int(sec.number), float(sec.start_m), float(sec.end_m)] for sec in layout.sections]
    if noise:
        for result, n in zip(results, batch_noise(batch, results[0].acc.shape, noise)):
            result.acc = result.acc + n
    for spec, result in zip(batch, results):
        simulated = {k: result.meta[k] for k in SIMULATED_META}
        arrays = result.arrays()
        if not spec.meta["contact_outputs"]:
            arrays = {k: v for k, v in arrays.items() if k not in result.extra}
        write_run(spec.path, arrays, {**spec.meta, **simulated, "sections": sections})
    return [spec.run_id for spec in batch]


def _die_with_parent(parent_pid: int) -> None:
    """Worker initializer: leave Ctrl-C to the parent and die when the parent does.

    SIGINT is ignored (Ctrl-C reaches the whole process group; the parent decides and stops
    the workers), SIGTERM keeps its default action (immediate exit), and on Linux the kernel
    sends SIGTERM when the parent dies, whatever killed it.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, int(signal.SIGTERM))
    if os.getppid() != parent_pid:  # the parent died before the line above
        os._exit(1)


@contextlib.contextmanager
def _stop_requests() -> Iterator[list[int]]:
    """While the pool runs, SIGINT and SIGTERM only record a stop request (yielded list).

    The main thread then waits on the futures in short slices and checks the list, instead
    of taking a ``KeyboardInterrupt`` at an arbitrary point inside ``concurrent.futures``
    (where it can leave a future's lock held and the exiting interpreter waiting on it).
    """
    stop: list[int] = []

    def request(signum: int, frame: object) -> None:
        stop.append(signum)

    try:
        previous = {s: signal.signal(s, request) for s in HANDLED_SIGNALS}
    except ValueError:  # not the main thread: no handlers, nothing to restore
        yield stop
        return
    try:
        yield stop
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued batches and stop the running ones (SIGTERM, then SIGKILL)."""
    workers = multiprocessing.active_children()
    for proc in workers:
        proc.terminate()
    for proc in workers:
        proc.join(WORKER_STOP_GRACE_S)
        if proc.is_alive():
            proc.kill()
            proc.join(WORKER_STOP_GRACE_S)
    pool.shutdown(wait=False, cancel_futures=True)


def simulate_campaign(cfg: DictConfig) -> list[Path]:
    """Simulate every run of ``cfg.simulate`` not already on disk.

    Parameters
    ----------
    cfg : DictConfig
        The composed root config.

    Returns
    -------
    list of Path
        All run files of the campaign (existing and new).

    Raises
    ------
    RuntimeError
        If any batch failed; the failures are named, the other runs are kept.
    Interrupted
        On SIGINT or SIGTERM (or KeyboardInterrupt): the finished files are kept, the workers
        stopped; its ``detail`` says how many files are kept and how to resume.
    """
    batches = plan_runs(cfg)
    check_below_critical_speed(cfg, batches)
    out_dir = Path(cfg.paths.raw_dir) / str(cfg.simulate.campaign)
    # only this command's own run files: a shard of the same campaign may be writing the
    # others, from another host whose PIDs cannot be checked here (docs: README, Cluster)
    own = [spec.path.name for batch in batches for spec in batch]
    for stale in remove_stale_temp_files(out_dir, own):
        log.info("removed %s, left by a writer that was killed", stale)
    overwrite = bool(cfg.simulate.overwrite)
    todo = [b for b in ([s for s in batch if not _is_done(s, overwrite)] for batch in batches) if b]
    n_total = sum(len(b) for b in batches)
    n_todo = sum(len(b) for b in todo)
    log.info("campaign %s: %d runs, %d to simulate", cfg.simulate.campaign, n_total, n_todo)
    cfg_yaml = OmegaConf.to_yaml(cfg, resolve=True)
    failures = []
    n_jobs = int(cfg.simulate.n_jobs)
    todo = worker_tasks(todo, n_jobs)
    n_jobs = max(1, min(n_jobs, len(todo) or 1))
    pool = None
    try:
        with tqdm(total=n_todo, desc="simulate", unit="run") as bar:
            if n_jobs == 1:
                for batch in todo:
                    try:
                        bar.update(len(simulate_and_write_batch(cfg_yaml, batch)))
                    except Exception as exc:  # noqa: BLE001 - a failed batch must not stop the others
                        failures.append((batch, exc))
            else:
                pool = ProcessPoolExecutor(max_workers=n_jobs, initializer=_die_with_parent,
                                           initargs=(os.getpid(),))
                futures = {pool.submit(simulate_and_write_batch, cfg_yaml, b): b for b in todo}
                with _stop_requests() as stop:
                    pending = set(futures)
                    while pending and not stop:
                        done, pending = wait(pending, timeout=STOP_POLL_S,
                                             return_when=FIRST_COMPLETED)
                        for fut in done:
                            try:
                                bar.update(len(fut.result()))
                            except Exception as exc:  # noqa: BLE001 - as above
                                failures.append((futures[fut], exc))
                if stop:
                    raise Interrupted(stop[0])
                pool.shutdown(wait=True)
    except KeyboardInterrupt as exc:  # Interrupted (SIGINT, SIGTERM) or a bare Ctrl-C
        with _stop_requests():  # a second Ctrl-C must not cut the clean-up short
            if pool is not None:
                _stop_workers(pool)
            remove_stale_temp_files(out_dir, own)  # the stopped workers' half-written files
        n_kept = sum(spec.path.exists() for batch in batches for spec in batch)
        detail = (f"kept {n_kept} of {n_total} run files in {out_dir}; run the same command "
                  f"again to simulate the other {n_total - n_kept} (finished runs are skipped)")
        raise Interrupted(getattr(exc, "signum", signal.SIGINT), detail) from None
    if failures:
        lines = [f"  {', '.join(s.run_id for s in b)}: {type(e).__name__}: {e}" for b, e in failures]
        raise RuntimeError(f"{len(failures)} batch(es) failed, no file written for them:\n" + "\n".join(lines))
    return [spec.path for batch in batches for spec in batch]


@hydra.main(config_path=CONF_DIR, config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Console entry point of ``damperml-simulate`` (Hydra reports errors and exits 1).

    SIGINT and SIGTERM end it with one line and status 130 or 143
    (:func:`damperml.apps.interrupts.handle_interrupts`).
    """
    with handle_interrupts("damperml-simulate"):
        paths = simulate_campaign(cfg)
    log.info("%d run files in %s", len(paths), Path(cfg.paths.raw_dir) / str(cfg.simulate.campaign))
