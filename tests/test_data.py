"""Run files and feature datasets: format, reproducibility, verification, splits, loaders."""

from __future__ import annotations

import dataclasses

import json

import numpy as np
import pandas as pd
import pytest
import torch

from damperml.channels import CHANNELS
from damperml.ml.datasets import (
    TABLE_REQUIRED,
    DatasetError,
    FeatureDataset,
    load_dataset,
    make_dataloader,
    manifest_content_hash,
    save_dataset,
    split_dataset,
)
from damperml.ml.features import binned_psd, build_dataset
from damperml.runs import (
    RunFileError,
    read_run,
    read_run_meta,
    run_input_hash,
    write_run,
)
from damperml.testing import make_synthetic_dataset, make_synthetic_run

STUDY_SPLIT = {"train": {"sections": [1, 2, 3, 4]}, "val": {"sections": [6]},
               "test": {"sections": [5]}}


def _write_campaign(raw_dir, seeds=(0,), speeds=(100.0, 160.0)):
    paths = []
    for scenario, category, fractions in (("Sc1", 0, {}), ("Sc7", 3, {"1L": 0.1, "1R": 0.1})):
        for speed in speeds:
            for seed in seeds:
                run_id = f"{scenario}-v{int(speed)}-s{seed}"
                arrays, meta = make_synthetic_run(run_id, scenario=scenario, category=category,
                                                  damper_fractions=fractions, speed_kmh=speed,
                                                  seed=seed)
                paths.append(write_run(raw_dir / f"{run_id}.npz", arrays, meta))
    return paths


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    return _write_campaign(tmp_path_factory.mktemp("raw"), seeds=(0, 7))


@pytest.fixture(scope="module")
def dataset_dir(campaign, tmp_path_factory):
    out = tmp_path_factory.mktemp("features")
    build_dataset(campaign, {}, "v1", out)
    return out


# -- run files ---------------------------------------------------------------------------------


def test_run_round_trip_and_identical_bytes(tmp_path):
    arrays, meta = make_synthetic_run("r", speed_kmh=160.0)
    arrays["wheel_force_y_N"] = np.ones((arrays["time_s"].size, 8))
    p1 = write_run(tmp_path / "a" / "r.npz", arrays, meta)
    p2 = write_run(tmp_path / "b" / "r.npz", arrays, meta)
    assert p1.read_bytes() == p2.read_bytes()  # no timestamps in the zip
    assert [p.name for p in p1.parent.iterdir()] == ["r.npz"]  # no temp file left
    rec = read_run(p1)
    np.testing.assert_array_equal(rec.acc, arrays["acc"])
    assert rec.acc.dtype == np.float64 and rec.channels == CHANNELS
    assert rec.extra["wheel_force_y_N"].shape == (arrays["time_s"].size, 8)
    assert rec.meta["run_id"] == "r" and rec.fs_hz == 200.0 and len(rec.sections) == 6
    assert rec.content_hash == read_run(p2).content_hash
    arrays["acc"] = arrays["acc"].copy()
    arrays["acc"][5, 3] += 1e-9
    assert read_run(write_run(tmp_path / "c.npz", arrays, meta)).content_hash != rec.content_hash


def test_run_input_hash_is_stable_and_order_free():
    a = {"scenario": "Sc4", "speed_kmh": 160.0, "faults": {"1L": 0.1}, "seeds": (1, 2)}
    b = {"seeds": [1, 2], "faults": {"1L": np.float64(0.1)}, "speed_kmh": 160.0, "scenario": "Sc4"}
    assert run_input_hash(a) == run_input_hash(b)
    assert len(run_input_hash(a)) == 64
    assert run_input_hash(a) != run_input_hash({**a, "speed_kmh": 100.0})
    with pytest.raises(ValueError, match="not JSON"):
        run_input_hash({"x": object()})
    with pytest.raises(ValueError):
        run_input_hash({"x": float("nan")})


def test_write_run_rejects_bad_arrays(tmp_path):
    arrays, meta = make_synthetic_run("r")
    with pytest.raises(ValueError, match="acc has shape"):
        write_run(tmp_path / "r.npz", {**arrays, "acc": arrays["acc"][:, :35]}, meta)
    with pytest.raises(ValueError, match="meta lacks"):
        write_run(tmp_path / "r.npz", arrays, {k: v for k, v in meta.items() if k != "fs_hz"})
    with pytest.raises(ValueError, match="uniformly"):
        t = arrays["time_s"].copy()
        t[10:] += 0.001
        write_run(tmp_path / "r.npz", {**arrays, "time_s": t}, meta)
    with pytest.raises(ValueError, match="channels differ"):
        write_run(tmp_path / "r.npz", {**arrays, "channels": np.array(CHANNELS[::-1])}, meta)
    assert not list(tmp_path.iterdir())


def test_read_run_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_run(tmp_path / "missing.npz")
    arrays, meta = make_synthetic_run("r")
    good = write_run(tmp_path / "r.npz", arrays, meta).read_bytes()
    (tmp_path / "cut.npz").write_bytes(good[: len(good) // 2])
    with pytest.raises(RunFileError, match="truncated"):
        read_run(tmp_path / "cut.npz")
    # a file written by other means with a renamed channel
    channels = list(CHANNELS)
    channels[4] = "axlebox_9X_z"
    np.savez(tmp_path / "bad.npz", time_s=arrays["time_s"], distance_m=arrays["distance_m"],
             acc=arrays["acc"], channels=np.array(channels), meta_json=np.array(json.dumps(meta)))
    with pytest.raises(RunFileError, match="axlebox_9X_z"):
        read_run(tmp_path / "bad.npz")
    np.savez(tmp_path / "short.npz", time_s=arrays["time_s"], distance_m=arrays["distance_m"][:-1],
             acc=arrays["acc"], channels=np.array(CHANNELS), meta_json=np.array(json.dumps(meta)))
    with pytest.raises(RunFileError, match="distance_m has shape"):
        read_run(tmp_path / "short.npz")


# -- datasets ------------------------------------------------------------------------------------


def test_dataset_layout_and_content(dataset_dir, campaign):
    ds = load_dataset(dataset_dir, "v1")
    assert ds.X.shape == (len(campaign) * 6, 91, 36) and ds.X.dtype == np.float32
    assert len(ds) == len(campaign) * 6
    assert set(TABLE_REQUIRED) <= set(ds.table.columns)
    assert ds.channels == CHANNELS and ds.freqs_hz.shape == (91,)
    assert sorted(ds.table["section"].unique()) == [1, 2, 3, 4, 5, 6]
    manifest = json.loads((dataset_dir / "v1" / "manifest.json").read_text())
    assert len(manifest["source_runs"]) == len(campaign)
    assert manifest["features_config"]["normalisation"] == "per_channel_max"
    # a row is the features of its run's section
    row = ds.table.iloc[9]
    rec = read_run(next(p for p in campaign if p.stem == row["run_id"]))
    sec = {n: (a, b) for n, a, b in rec.sections}[row["section"]]
    sel = (rec.distance_m >= sec[0]) & (rec.distance_m < sec[1])
    np.testing.assert_allclose(ds.X[9], binned_psd(rec.acc[sel], rec.fs_hz).values, rtol=1e-6)
    assert row["run_hash"] == rec.content_hash
    assert row["fault_1L"] == rec.meta["damper_fractions"].get("1L", 1.0)


def test_same_inputs_give_bit_identical_datasets(campaign, dataset_dir, tmp_path):
    out = build_dataset(list(reversed(campaign)), {}, "v1", tmp_path)
    for name in ("X.npy", "table.csv", "manifest.json"):
        assert (out / name).read_bytes() == (dataset_dir / "v1" / name).read_bytes()


def test_existing_version_is_skipped_or_refused(campaign, tmp_path):
    out = build_dataset(campaign, {}, "v1", tmp_path)
    mtime = (out / "X.npy").stat().st_mtime_ns
    assert build_dataset(campaign, {}, "v1", tmp_path) == out  # identical: skipped
    assert (out / "X.npy").stat().st_mtime_ns == mtime
    with pytest.raises(FileExistsError, match="new version"):
        build_dataset(campaign, {"normalisation": "matrix_max"}, "v1", tmp_path)
    with pytest.raises(FileExistsError):
        build_dataset(campaign[:2], {}, "v1", tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v1"]  # no temp dir left
    with pytest.raises(ValueError, match="version"):
        build_dataset(campaign, {}, "../v2", tmp_path)


def test_save_dataset_round_trips_a_built_version(dataset_dir, tmp_path):
    ds = load_dataset(dataset_dir, "v1")
    assert ds.features_config["normalisation"] == "per_channel_max"
    assert sorted(ds.source_runs) == sorted(ds.table["run_id"].unique())
    out = save_dataset(ds, tmp_path, "copy")
    for name in ("X.npy", "table.csv"):  # the one writer: same bytes as build_dataset's
        assert (out / name).read_bytes() == (dataset_dir / "v1" / name).read_bytes()
    m_src = json.loads((dataset_dir / "v1" / "manifest.json").read_text())
    m_new = json.loads((out / "manifest.json").read_text())
    assert m_new.pop("version") == "copy" and m_src.pop("version") == "v1"
    assert m_new == m_src  # content hash ignores the version name
    again = load_dataset(tmp_path, "copy")
    assert again.content_hash == ds.content_hash and again.version == "copy"


def test_save_dataset_skips_identical_refuses_different_and_checks_input(tmp_path):
    ds = make_synthetic_dataset(n_per_class=1, seed=3)  # version "synthetic", no config
    out = save_dataset(ds, tmp_path)
    assert out == tmp_path / "synthetic"
    back = load_dataset(tmp_path, "synthetic")
    np.testing.assert_array_equal(back.X, ds.X)
    pd.testing.assert_frame_equal(back.table, ds.table, check_dtype=False)
    assert back.features_config is None and back.source_runs is None
    mtime = (out / "X.npy").stat().st_mtime_ns
    assert save_dataset(ds, tmp_path) == out and (out / "X.npy").stat().st_mtime_ns == mtime
    changed = make_synthetic_dataset(n_per_class=1, seed=3)
    changed.X[7, 3, 2] += 1e-3
    with pytest.raises(FileExistsError, match="new version name"):
        save_dataset(changed, tmp_path)
    relabelled = make_synthetic_dataset(n_per_class=1, seed=3)
    relabelled.table.loc[0, "category"] = 4
    with pytest.raises(FileExistsError):
        save_dataset(relabelled, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["synthetic"]  # no temp dir left
    sub = ds.select((ds.table["section"] == 5).to_numpy())
    with pytest.raises(ValueError, match="sample"):
        save_dataset(sub, tmp_path, "sec5")
    sub.table["sample"] = np.arange(len(sub))
    np.testing.assert_array_equal(load_dataset(save_dataset(sub, tmp_path, "sec5").parent,
                                               "sec5").X, sub.X)
    with pytest.raises(ValueError, match="version"):
        save_dataset(ds, tmp_path, "../up")
    with pytest.raises(ValueError, match="lacks columns"):
        save_dataset(FeatureDataset(ds.X, ds.table.drop(columns="scenario"), ds.freqs_hz,
                                    ds.channels, "x", ""), tmp_path)
    with pytest.raises(ValueError, match="repeated names"):  # any order: the layout's
        save_dataset(FeatureDataset(ds.X, ds.table, ds.freqs_hz,
                                    ds.channels[:-1] + ds.channels[:1], "x", ""), tmp_path)


@pytest.mark.parametrize("same", [True, False])
def test_save_dataset_loses_a_race_cleanly(tmp_path, monkeypatch, same):
    """Another writer creates the version between the existence check and the rename."""

    import damperml.ml.datasets as datasets_mod

    ds = make_synthetic_dataset(n_per_class=1, seed=0)
    other = make_synthetic_dataset(n_per_class=1, seed=0 if same else 1)
    real_rename = datasets_mod.os.rename

    def racing_rename(src, dst):
        monkeypatch.setattr(datasets_mod.os, "rename", real_rename)
        save_dataset(other, tmp_path)  # the competitor wins
        return real_rename(src, dst)

    monkeypatch.setattr(datasets_mod.os, "rename", racing_rename)
    if same:
        assert save_dataset(ds, tmp_path) == tmp_path / "synthetic"
    else:
        with pytest.raises(FileExistsError, match="different content"):
            save_dataset(ds, tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["synthetic"]
    np.testing.assert_array_equal(load_dataset(tmp_path, "synthetic").X, other.X)


def _copy_dataset(src, dst):
    dst.mkdir()
    for name in ("X.npy", "table.csv", "manifest.json"):
        (dst / name).write_bytes((src / name).read_bytes())
    return dst


def _rewrite(ds_dir, X=None, table=None, **manifest_changes):
    """Rewrite files and keep the manifest's hashes consistent (a buggy writer, not damage)."""
    import hashlib
    import io

    m = json.loads((ds_dir / "manifest.json").read_text())
    if X is not None:
        buf = io.BytesIO()
        np.save(buf, X)
        (ds_dir / "X.npy").write_bytes(buf.getvalue())
    if table is not None:
        (ds_dir / "table.csv").write_bytes(table.to_csv(index=False, lineterminator="\n").encode())
    for name, key in (("X.npy", "x"), ("table.csv", "table")):
        data = (ds_dir / name).read_bytes()
        m[f"{key}_sha256"], m[f"{key}_bytes"] = hashlib.sha256(data).hexdigest(), len(data)
    m.update(manifest_changes)
    m["content_hash"] = manifest_content_hash(m)
    (ds_dir / "manifest.json").write_text(json.dumps(m))


def test_load_errors(dataset_dir, tmp_path):
    src = dataset_dir / "v1"
    with pytest.raises(FileNotFoundError, match=r"available: \['v1'\]"):
        load_dataset(dataset_dir, "v9")
    d = _copy_dataset(src, tmp_path / "cut")
    data = (d / "X.npy").read_bytes()
    (d / "X.npy").write_bytes(data[:-100])
    with pytest.raises(DatasetError, match="truncated"):
        load_dataset(tmp_path, "cut")
    d = _copy_dataset(src, tmp_path / "edited")
    text = (d / "table.csv").read_text().replace(",Sc7,", ",Sc8,", 1)
    (d / "table.csv").write_text(text)
    with pytest.raises(DatasetError, match="modified"):
        load_dataset(tmp_path, "edited")
    X = np.load(src / "X.npy")
    table = pd.read_csv(src / "table.csv")
    d = _copy_dataset(src, tmp_path / "rows")
    _rewrite(d, table=table.iloc[:-1])
    with pytest.raises(DatasetError, match="rows mismatch"):
        load_dataset(tmp_path, "rows")
    d = _copy_dataset(src, tmp_path / "bins")
    _rewrite(d, X=X[:, :90])
    with pytest.raises(DatasetError, match="90 bins"):
        load_dataset(tmp_path, "bins")
    d = _copy_dataset(src, tmp_path / "chans")  # any unique names (a layout's), as many as X's
    _rewrite(d, channels=list(CHANNELS[:-1]))
    with pytest.raises(DatasetError, match="channels"):
        load_dataset(tmp_path, "chans")
    d = _copy_dataset(src, tmp_path / "hash")
    m = json.loads((d / "manifest.json").read_text())
    m["features_config"]["normalisation"] = "none"
    (d / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match="content_hash"):
        load_dataset(tmp_path, "hash")


def test_study_split_has_no_section_leak(dataset_dir):
    ds = load_dataset(dataset_dir, "v1")
    parts = split_dataset(ds, STUDY_SPLIT)
    assert list(parts) == ["train", "val", "test"]
    sections = {k: set(v.table["section"]) for k, v in parts.items()}
    assert sections == {"train": {1, 2, 3, 4}, "val": {6}, "test": {5}}
    samples = [set(v.table["sample"]) for v in parts.values()]
    assert not (samples[0] & samples[1] or samples[0] & samples[2] or samples[1] & samples[2])
    assert sum(len(v) for v in parts.values()) == len(ds)
    # rows of a subset are the parent's rows
    test = parts["test"]
    np.testing.assert_array_equal(test.X, ds.X[test.table["sample"].to_numpy()])
    assert test.content_hash != ds.content_hash
    with pytest.raises(ValueError, match=r"in both 'train' and 'test' \(sections \[5\]"):
        split_dataset(ds, {"train": {"sections": [1, 5]}, "test": {"sections": [5]}})
    with pytest.raises(ValueError, match="selects no sample"):
        split_dataset(ds, {"train": {"sections": [1]}, "test": {"sections": [5], "seeds": [100]}})
    with pytest.raises(ValueError, match=r"split\.train: unknown key\(s\) \['seed'\]"):
        split_dataset(ds, {"train": {"sections": [1], "seed": [0]}})
    with pytest.raises(ValueError, match=r"split\.train\.sections = \[\]: must be a list of one "
                                         r"or more values each an integer or null"):
        split_dataset(ds, {"train": {"sections": []}})


def test_held_out_seeds_share_sections_but_never_a_sample_or_track(dataset_dir):
    """Validation on held-out seeds over every section: subsets share sections, not tracks."""
    ds = load_dataset(dataset_dir, "v1")
    parts = split_dataset(ds, {"train": {"seeds": [0]}, "val": {"seeds": [7]}})
    assert {k: sorted(set(v.table["section"])) for k, v in parts.items()} == {
        "train": [1, 2, 3, 4, 5, 6], "val": [1, 2, 3, 4, 5, 6]}
    assert {k: set(v.table["seed"]) for k, v in parts.items()} == {"train": {0}, "val": {7}}
    assert len(parts["train"]) + len(parts["val"]) == len(ds)
    # overlapping seeds on a shared section: samples in both subsets, named
    with pytest.raises(ValueError, match=r"sample\(s\) are in both 'train' and 'val'"):
        split_dataset(ds, {"train": {"seeds": [0, 7]}, "val": {"seeds": [7], "sections": [6]}})
    # other speeds do not make other track: the same section of the same seed is refused
    with pytest.raises(ValueError, match=r"track section 6 .*seed 0.* in both 'train' and "
                                         r"'test'.*disjoint seeds"):
        split_dataset(ds, {"train": {"speed_kmh_range": [90, 110]},
                           "test": {"speed_kmh_range": [150, 170], "sections": [6]}})
    # campaigns filter: the runs of this dataset belong to campaign "synthetic"
    assert set(ds.table["campaign"]) == {"synthetic"}
    part = split_dataset(ds, {"train": {"campaigns": ["synthetic"], "sections": [1]}})["train"]
    assert set(part.table["section"]) == {1} and len(part) == len(ds) // 6
    with pytest.raises(ValueError, match="selects no sample"):
        split_dataset(ds, {"train": {"campaigns": ["other"]}})
    no_campaign = make_synthetic_dataset(n_per_class=1)
    with pytest.raises(ValueError, match="no 'campaign' column"):
        split_dataset(no_campaign, {"train": {"campaigns": ["synthetic"]}})


def test_a_seed_is_the_same_track_in_every_campaign(dataset_dir):
    """A held-out campaign that reuses a training seed on the same track and spectrum would
    test on trained rail geometry: refused across campaigns, allowed for other seeds."""
    ds = load_dataset(dataset_dir, "v1")
    table = ds.table.copy()
    table["irregularity"] = "german_high"
    table["campaign"] = np.where(table["speed_kmh"] > 130, "held-out", "training")
    two = dataclasses.replace(ds, table=table)
    with pytest.raises(ValueError, match=r"track section \d .*seed 0.* in both 'train' and "
                                         r"'test'.*same rail geometry in every campaign"):
        split_dataset(two, {"train": {"campaigns": ["training"]},
                            "test": {"campaigns": ["held-out"], "seeds": [0]}})
    parts = split_dataset(two, {"train": {"campaigns": ["training"], "seeds": [0]},
                                "test": {"campaigns": ["held-out"], "seeds": [7]}})
    assert set(parts["test"].table["seed"]) == {7}
    # another spectrum is another rail geometry, even for the same seed
    other = table.copy()
    other.loc[other["campaign"] == "held-out", "irregularity"] = "german_low"
    split_dataset(dataclasses.replace(ds, table=other),
                  {"train": {"campaigns": ["training"]}, "test": {"campaigns": ["held-out"]}})


def test_split_filters_seeds_and_speeds(dataset_dir):
    ds = load_dataset(dataset_dir, "v1")
    parts = split_dataset(ds, {"train": {"sections": [1, 2, 3, 4], "seeds": [0]},
                               "test": {"sections": [5], "seeds": [7],
                                        "speed_kmh_range": [150, 170]}})
    assert set(parts["train"].table["seed"]) == {0}
    assert set(parts["test"].table["seed"]) == {7}
    assert set(parts["test"].table["speed_kmh"]) == {160.0}


def test_numpy_and_torch_views(dataset_dir):
    ds = load_dataset(dataset_dir, "v1")
    X, y = ds.to_numpy()
    assert X.shape == (len(ds), 91 * 36) and X.dtype == np.float32 and y.dtype == np.int64
    np.testing.assert_array_equal(X[3].reshape(91, 36), ds.X[3])
    assert set(y) == {0, 3}
    from damperml.ml.datasets import TorchFeatureDataset

    tds = TorchFeatureDataset(ds)
    assert isinstance(tds, torch.utils.data.Dataset) and len(tds) == len(ds)
    x0, y0 = tds[0]
    assert x0.shape == (91, 36) and x0.dtype == torch.float32 and y0.dtype == torch.int64
    order = [torch.cat([b[1] for b in make_dataloader(ds, 5, True, seed=3)]) for _ in range(2)]
    assert torch.equal(order[0], order[1])  # same seed, same order
    assert sorted(order[0].tolist()) == sorted(y.tolist())
    xb, yb = next(iter(make_dataloader(tds, 4, False, seed=0)))
    assert xb.shape == (4, 91, 36) and torch.equal(yb, torch.from_numpy(y[:4]))


def test_synthetic_dataset_fixture_is_complete_deterministic_and_learnable():
    ds = make_synthetic_dataset(n_per_class=2, seed=1)
    assert isinstance(ds, FeatureDataset) and len(ds) == 5 * 6 * 2 * 2
    assert ds.X.shape[1:] == (91, 36) and ds.X.dtype == np.float32
    assert set(TABLE_REQUIRED) <= set(ds.table.columns)
    assert sorted(ds.table["section"].unique()) == [1, 2, 3, 4, 5, 6]
    assert sorted(ds.table["speed_kmh"].unique()) == [100.0, 160.0]
    assert sorted(ds.table["category"].unique()) == [0, 1, 2, 3, 4]
    again = make_synthetic_dataset(n_per_class=2, seed=1)
    assert again.content_hash == ds.content_hash and np.array_equal(again.X, ds.X)
    assert make_synthetic_dataset(n_per_class=2, seed=2).content_hash != ds.content_hash
    # nearest class centroid trained on sections 1-4 grades section 5 well above chance (0.2)
    parts = split_dataset(ds, STUDY_SPLIT)
    Xtr, ytr = parts["train"].to_numpy()
    Xte, yte = parts["test"].to_numpy()
    centroids = np.stack([Xtr[ytr == c].mean(0) for c in range(5)])
    pred = np.argmin(((Xte[:, None, :] - centroids[None]) ** 2).sum(-1), axis=1)
    assert (pred == yte).mean() >= 0.8


def test_atomic_write_leaves_old_file_and_no_temp_on_failure(tmp_path):
    from damperml.io import atomic_write, atomic_write_text

    target = tmp_path / "sub" / "report.md"
    atomic_write_text(target, "old")
    assert target.read_text() == "old"

    def broken(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise KeyboardInterrupt  # an interrupted writer

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, broken)
    assert target.read_text() == "old"
    assert sorted(p.name for p in target.parent.iterdir()) == ["report.md"]


def test_read_run_meta_equals_read_run_meta_and_rejects_truncated(tmp_path):
    arrays, meta = make_synthetic_run()
    path = write_run(tmp_path / "r.npz", arrays, meta)
    assert read_run_meta(path) == read_run(path).meta
    cut = tmp_path / "cut.npz"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(RunFileError, match="truncated"):
        read_run_meta(cut)
    with pytest.raises(FileNotFoundError):
        read_run_meta(tmp_path / "missing.npz")
