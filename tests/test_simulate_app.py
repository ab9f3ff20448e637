"""damperml-simulate: planning, resumable runs keyed by input hash, clear errors."""

import os

import numpy as np
import pytest
from conftest import compose_config

from damperml.apps import simulate as simulate_app
from damperml.apps.simulate import campaign_irregularity, plan_runs, simulate_campaign
from damperml.channels import CHANNELS
from damperml.ml.features import run_features
from damperml.runs import HASH_SCHEMA, read_run, write_run
from damperml.sim.simulation import critical_speed_kmh
from damperml.sim.vehicle import load_vehicle


def _cfg(tmp_path, *overrides):
    return compose_config(
        "simulate.s_start_m=200", "simulate.s_end_m=320", "simulate.scenarios=[Sc1,Sc4]",
        "simulate.speeds_kmh=[100]", "simulate.n_jobs=1", *overrides, root=tmp_path,
    )


def test_plan_expands_study_default_into_two_batches_of_eight(tmp_path):
    batches = plan_runs(compose_config(root=tmp_path))
    assert [len(b) for b in batches] == [8, 8]  # Sc1-Sc8 at 100 and 160 km/h, seed 0
    assert {b[0].speed_kmh for b in batches} == {100.0, 160.0}
    hashes = [s.input_hash for b in batches for s in b]
    assert len(set(hashes)) == 16  # every run has its own inputs
    sc4 = next(s for s in batches[0] if s.scenario.name == "Sc4")
    assert sc4.meta["category"] == 2 and sc4.meta["damper_fractions"]["1L"] == 0.1
    # the study's excitation: 5-1000 m, 200 harmonics
    assert (sc4.meta["wavelength_min_m"], sc4.meta["wavelength_max_m"]) == (5.0, 1000.0)


def test_extended_campaign_carries_its_excitation(tmp_path):
    """simulate=extended alone defines its data (down to 1 m); experiment=paper keeps 5 m."""
    extended = compose_config("simulate=extended", root=tmp_path)
    assert campaign_irregularity(extended)["wavelength_min_m"] == 1.0
    assert extended.irregularity.wavelength_min_m == 5.0  # the group itself is unchanged
    assert campaign_irregularity(compose_config("experiment=extended", root=tmp_path))[
        "wavelength_min_m"] == 1.0
    assert campaign_irregularity(compose_config("experiment=paper", root=tmp_path))[
        "wavelength_min_m"] == 5.0
    # another campaign with other seeds and speeds gets the same excitation
    other = compose_config("simulate=extended", "simulate.campaign=more", "simulate.seeds=[42]",
                           root=tmp_path)
    assert campaign_irregularity(other) == campaign_irregularity(extended)
    # a band change changes every input hash: runs of another band are never taken as done
    study = _cfg(tmp_path)
    short = _cfg(tmp_path, "simulate.irregularity.wavelength_min_m=1.0")
    for a, b in zip(plan_runs(study)[0], plan_runs(short)[0]):
        assert a.run_id == b.run_id and a.input_hash != b.input_hash
        assert b.meta["wavelength_min_m"] == 1.0
    with pytest.raises(ValueError, match=r"simulate.irregularity: unknown key\(s\) \['n_harmonics'\]"):
        plan_runs(_cfg(tmp_path, "+simulate.irregularity.n_harmonics=300"))


def test_payload_variation_is_reproducible_and_within_its_range(tmp_path):
    cfg = _cfg(tmp_path, "simulate.seeds=[0,1,2]", "simulate.speeds_kmh=[100,160]",
               "simulate.payload_kg=500", "simulate.payload_variation={max_kg: 4000}")
    payloads = [b[0].payload_kg for b in plan_runs(cfg)]
    assert len(set(payloads)) == 6 and all(500 <= p <= 4500 for p in payloads)
    assert all(len({s.payload_kg for s in b}) == 1 for b in plan_runs(cfg))  # one per batch
    assert payloads == [b[0].payload_kg for b in plan_runs(cfg)]


def test_speed_sampling_is_reproducible_per_seed(tmp_path):
    cfg = _cfg(tmp_path, "simulate=extended", "simulate.seeds=[3,100]")
    speeds = [b[0].speed_kmh for b in plan_runs(cfg)]
    assert len(speeds) == 4 and all(80 <= v <= 160 for v in speeds)
    cfg2 = _cfg(tmp_path, "simulate=extended", "simulate.seeds=[100]")
    assert [b[0].speed_kmh for b in plan_runs(cfg2)] == speeds[2:]  # adding seed 3 changed nothing


def test_runs_are_written_skipped_when_unchanged_and_resumed(tmp_path):
    cfg = _cfg(tmp_path)
    paths = simulate_campaign(cfg)
    assert [p.name for p in paths] == ["Sc1_v100_seed0.npz", "Sc4_v100_seed0.npz"]
    rec = read_run(paths[1])
    assert rec.acc.shape[1] == len(CHANNELS) and np.isfinite(rec.acc).all()
    assert rec.meta["scenario"] == "Sc4" and rec.meta["damper_fractions"]["1L"] == 0.1
    assert rec.meta["sections"][0][0] == 1
    # what only the simulation knows is kept: where the run ended and its hunting speed
    assert rec.meta["s_end_m"] == pytest.approx(rec.distance_m[-1])
    assert rec.meta["s_end_m"] == pytest.approx(320.0, abs=100 / 3.6 / 200)
    sc4 = load_vehicle(faults={"1L": 0.1})
    assert rec.meta["critical_speed_kmh"] == critical_speed_kmh(sc4)
    # The faulty run differs from the nominal one only through the damper.
    nominal = read_run(paths[0])
    assert not np.allclose(rec.acc, nominal.acc)
    mtimes = [p.stat().st_mtime_ns for p in paths]
    simulate_campaign(cfg)  # same inputs: nothing recomputed
    assert [p.stat().st_mtime_ns for p in paths] == mtimes
    paths[0].unlink()  # an interrupted campaign: only the missing run is simulated again
    simulate_campaign(cfg)
    assert paths[0].exists() and paths[1].stat().st_mtime_ns == mtimes[1]
    again = read_run(paths[0])
    assert np.array_equal(again.acc, nominal.acc)  # deterministic
    assert not [f for f in os.listdir(paths[0].parent) if not f.endswith(".npz")]  # no temp files


def test_integrator_and_hash_schema_are_in_the_hash_and_the_meta(tmp_path, monkeypatch):
    """Hash schema 2: the integrator is always an input (schema 1 left etd2 out), and the run
    file records the scheme, the hash schema and the sensor layout."""
    hashed = []
    real_hash = simulate_app.run_input_hash
    monkeypatch.setattr(simulate_app, "run_input_hash", lambda d: hashed.append(d) or real_hash(d))
    study = plan_runs(compose_config(root=tmp_path))[0][0]
    assert (hashed[0]["substeps"], hashed[0]["integrator"]) == (5, "etd3_pec")
    assert hashed[0]["hash_schema"] == HASH_SCHEMA == 2
    hashed.clear()
    etd2 = plan_runs(compose_config("simulate.integrator=etd2", root=tmp_path))[0][0]
    assert hashed[0]["integrator"] == "etd2" and etd2.input_hash != study.input_hash
    rec = read_run(simulate_campaign(_cfg(tmp_path, "simulate.scenarios=[Sc1]"))[0])
    assert (rec.meta["integrator"], rec.meta["substeps"]) == ("etd3_pec", 5)
    assert rec.meta["hash_schema"] == 2 and rec.layout.names == rec.channels == CHANNELS


# The hashes that files written under hash schema 1 hold (computed by that code, commit
# f887b03): the first run of the study's campaign (etd3_pec) and of the diagnosis campaigns
# (etd2, hashed without its integrator then), linear and real-profile coach.
SCHEMA_1_HASHES = {
    (): ("Sc1_v100_seed0", "ed232796f6de661fae0d3ac34fc5b1f082ac9f77448c195bdb981296f4f7d4d7"),
    ("experiment=diagnosis",): (
        "Sc1_v124.6_seed0_p3768.3kg",
        "a99ebf2ad54befbf38d6c0e1532d8a40a728e676d28e461c5e4e2e928f199e4f"),
    ("experiment=diagnosis_profile",): (
        "Sc1_v124.6_seed0_p3768.3kg",
        "360f0bcfa613938fb8bb15bb80078898543dfbed2ac6e921f1f47a39cb96fb11"),
}


@pytest.mark.parametrize("overrides", list(SCHEMA_1_HASHES))
def test_schema_1_hashes_of_existing_campaigns_are_recognised(tmp_path, overrides):
    """Existing campaigns keep their files: the plan knows the hash their files hold."""
    run_id, old_hash = SCHEMA_1_HASHES[overrides]
    first = plan_runs(compose_config(*overrides, root=tmp_path))[0][0]
    assert first.run_id == run_id
    assert first.legacy_hash == old_hash and first.input_hash != old_hash


def test_a_schema_1_file_is_resumed_not_resimulated_and_a_changed_one_refused(tmp_path):
    """A file under the old schema with the old hash of today's inputs is the same run (kept,
    not rewritten); with another hash it is a changed input, refused as before."""
    cfg = _cfg(tmp_path, "simulate.scenarios=[Sc1]")
    path = simulate_campaign(cfg)[0]
    rec = read_run(path)
    spec = plan_runs(cfg)[0][0]
    old_meta = {k: v for k, v in rec.meta.items() if k not in ("hash_schema", "sensors")}
    write_run(path, {"time_s": rec.time_s, "distance_m": rec.distance_m, "acc": rec.acc},
              {**old_meta, "input_hash": spec.legacy_hash})
    mtime = path.stat().st_mtime_ns
    simulate_campaign(cfg)
    assert path.stat().st_mtime_ns == mtime
    write_run(path, {"time_s": rec.time_s, "distance_m": rec.distance_m, "acc": rec.acc},
              {**old_meta, "input_hash": "0" * 64})
    with pytest.raises(FileExistsError, match="exists with input hash 0000"):
        simulate_campaign(cfg)


def test_runs_without_contact_outputs_hold_the_same_accelerations(tmp_path):
    """contact_outputs=false drops the per-wheel forces, not a bit of the accelerations; a
    campaign that later asks for them is told how to get them."""
    full = simulate_campaign(_cfg(tmp_path / "a", "simulate.scenarios=[Sc4]"))[0]
    lean = simulate_campaign(_cfg(tmp_path / "b", "simulate.scenarios=[Sc4]",
                                  "simulate.contact_outputs=false"))[0]
    a, b = read_run(full), read_run(lean)
    assert np.array_equal(a.acc, b.acc) and a.meta["input_hash"] == b.meta["input_hash"]
    with np.load(full) as zf, np.load(lean) as zl:
        dropped = set(zf.files) - set(zl.files)
    assert {"wheel_force_z_N", "creep_force_y_N", "flange_force_N"} <= dropped
    assert not {"acc", "time_s", "distance_m"} & dropped
    assert lean.stat().st_size < 0.5 * full.stat().st_size
    assert (a.meta["contact_outputs"], b.meta["contact_outputs"]) == (True, False)
    # the same run gives the same samples, whatever else its file holds
    cfg = {"kind": "transmissibility", "bins": {"width_hz": 1.0, "count": 20},
           "welch": {"segment_s": 2.0}, "normalisation": "none", "min_record_s": 3.0}
    (Xa, rows_a), (Xb, rows_b) = run_features(a, cfg), run_features(b, cfg)
    assert np.array_equal(Xa, Xb) and len(rows_a) > 0
    assert [{k: v for k, v in r.items() if k != "run_hash"} for r in rows_a] == \
        [{k: v for k, v in r.items() if k != "run_hash"} for r in rows_b]
    with pytest.raises(FileExistsError, match=r"Sc4_v100_seed0.*without contact outputs "
                                              r"\(simulate.contact_outputs=false\)"):
        simulate_campaign(_cfg(tmp_path / "b", "simulate.scenarios=[Sc4]"))
    with pytest.raises(ValueError, match="simulate.contact_outputs = 'no'"):
        plan_runs(_cfg(tmp_path, "simulate.contact_outputs=no"))


def test_noisy_runs_resumed_or_split_get_the_noise_of_the_whole_batch(tmp_path):
    """Sensor noise per run from its place in the planned batch: a resumed batch (only the
    second run missing) and a batch split over two workers write the files of the
    uninterrupted batch, bit for bit; the noise is the batch stream's, drawn in member order
    (as every campaign before), and has the asked-for level."""
    noisy = ("simulate.sensor_noise={std_ms2: 0.05}", "simulate.scenarios=[Sc1,Sc4,Sc6]")
    whole = simulate_campaign(_cfg(tmp_path / "a", *noisy))
    acc = [read_run(p).acc for p in whole]
    whole[1].unlink()
    simulate_campaign(_cfg(tmp_path / "a", *noisy))
    assert np.array_equal(read_run(whole[1]).acc, acc[1])
    split = simulate_campaign(_cfg(tmp_path / "b", *noisy, "simulate.n_jobs=2"))
    assert all(np.array_equal(read_run(p).acc, a) for p, a in zip(split, acc))
    clean = simulate_campaign(_cfg(tmp_path / "c", "simulate.scenarios=[Sc1,Sc4,Sc6]"))
    gen = np.random.default_rng([0, 1000, 0x401])
    for p, a in zip(clean, acc):
        noise = a - read_run(p).acc
        np.testing.assert_allclose(noise, gen.normal(0.0, 0.05, a.shape), atol=1e-12)
        assert abs(noise.std() / 0.05 - 1) < 0.02
    batch = plan_runs(_cfg(tmp_path / "a", *noisy))[0]
    with pytest.raises(ValueError, match="planned order"):
        list(simulate_app.batch_noise(batch[::-1], (3, 2), 0.05))


def test_worker_tasks_split_few_batches_and_put_the_longest_first(tmp_path):
    """2 batches (100, 160 km/h) on 2 workers: 4 tasks of 4 runs, 100 km/h first; every run
    once. Many batches stay whole, ordered by runs / speed."""
    batches = plan_runs(compose_config(root=tmp_path))
    tasks = simulate_app.worker_tasks(batches, 2)
    assert [(len(t), t[0].speed_kmh) for t in tasks] == [(4, 100.0)] * 2 + [(4, 160.0)] * 2
    run_ids = sorted(s.run_id for b in batches for s in b)
    assert sorted(s.run_id for t in tasks for s in t) == run_ids
    assert simulate_app.worker_tasks(batches, 1) == batches
    many = batches * 3
    assert [t[0].speed_kmh for t in simulate_app.worker_tasks(many, 2)] == [100.0] * 3 + [160.0] * 3


def test_changed_inputs_are_an_error_unless_overwrite(tmp_path):
    simulate_campaign(_cfg(tmp_path, "simulate.scenarios=[Sc1]"))
    changed = _cfg(tmp_path, "simulate.scenarios=[Sc1]", "simulate.fs_hz=250")
    with pytest.raises(FileExistsError, match="Sc1_v100_seed0.*inputs now hash"):
        simulate_campaign(changed)
    simulate_campaign(_cfg(tmp_path, "simulate.scenarios=[Sc1]", "simulate.fs_hz=250",
                           "simulate.overwrite=true"))
    assert read_run(tmp_path / "data/raw/study/Sc1_v100_seed0.npz").meta["fs_hz"] == 250.0


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("simulate.scenarios=[Sc9]", r"unknown scenario\(s\) \['Sc9'\]"),
        ("simulate.speeds_kmh=[0]", "speeds must be > 0"),
        ("simulate.seeds=[]", "simulate.seeds is empty"),
        ("simulate.speeds_kmh=[]", "simulate.speeds_kmh is empty"),
        ("+simulate.sensor_nosie={std_ms2: 0.05}", r"simulate: unknown key\(s\) \['sensor_nosie'\]"),
        ("simulate.sensor_noise={std: 0.05}", r"simulate.sensor_noise: unknown key\(s\) \['std'\]"),
        ("simulate.scenarios=[]", "simulate.scenarios is empty"),
        ("simulate.fs_hz=10", (r"simulate.fs_hz = 10 Hz gives a Nyquist frequency of 5 Hz, "
                               r"not above the feature band's top 20.02 Hz")),
        ("simulate.integrator=rk4",
         r"simulate.integrator = 'rk4'; expected one of \('etd2', 'etd3', 'etd3_pec'\)"),
        # values only a worker reads: refused in the plan, before any run is simulated
        ("simulate.sensor_noise={std_ms2: -0.05}",
         r"simulate.sensor_noise.std_ms2 = -0.05: must be >= 0 \[m/s\^2\]"),
        ("simulate.sensor_noise={std_ms2: nan}", r"simulate.sensor_noise.std_ms2 = nan: must be"),
        ("simulate.s_end_m=150", r"simulate.s_end_m = 150: must be > simulate.s_start_m = 200"),
        ("simulate.s_start_m=-5", r"simulate.s_start_m = -5: must be >= 0 \[m\]"),
        ("simulate.substeps=0", r"simulate.substeps = 0: must be an integer >= 1"),
        ("simulate.n_jobs=0", r"simulate.n_jobs = 0: must be an integer >= 1"),
        ("simulate.n_jobs=-1", r"simulate.n_jobs = -1: must be an integer >= 1"),
        # a campaign is a name: it cannot leave data/raw
        ("simulate.campaign=../../outside", r"simulate.campaign = '../../outside': must be a name"),
        ("simulate.campaign=/tmp/elsewhere", r"simulate.campaign = '/tmp/elsewhere': must be a name"),
    ],
)
def test_bad_config_names_the_parameter(tmp_path, override, message):
    with pytest.raises(ValueError, match=message):
        plan_runs(_cfg(tmp_path, override))


def test_failed_batch_is_named_and_leaves_no_file(tmp_path, monkeypatch):
    # Above the critical speed (~250 km/h) the campaign is refused before any batch starts.
    cfg = _cfg(tmp_path, "simulate.speeds_kmh=[400]")
    with pytest.raises(ValueError, match=r"Sc1_v400_seed0 \(400 >= 2\d\d\.\d km/h\)"):
        simulate_campaign(cfg)
    out = tmp_path / "data/raw/study"
    assert not out.exists() or not list(out.iterdir())

    # A batch that fails inside the simulation is named; the campaign goes on, writes nothing.
    def diverged(*args, **kwargs):
        raise FloatingPointError("state became NaN")

    monkeypatch.setattr(simulate_app, "simulate_batch", diverged)
    with pytest.raises(RuntimeError, match=r"Sc1_v100_seed0, Sc4_v100_seed0: FloatingPointError"):
        simulate_campaign(_cfg(tmp_path))
    assert not out.exists() or not list(out.iterdir())
