"""Binned Welch PSD features (section 7.1 of the damper study): closed forms and invariants."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import compose_config
from hypothesis import given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf
from scipy import signal

from damperml.channels import CHANNELS, WHEELS
from damperml.io import CONF_DIR
from damperml.ml.datasets import load_dataset
from damperml.ml.features import (
    BIN_WIDTH_HZ,
    FEATURE_KINDS,
    N_BINS,
    FeatureConfig,
    LogPSDSettings,
    TransmissibilitySettings,
    WelchSettings,
    WindowSettings,
    analysis_windows,
    bin_centres_hz,
    bin_psd,
    binned_psd,
    build_dataset,
    normalise_psd,
    psd_nfft,
    run_features,
    welch_psd,
    window_features,
)
from damperml.ml.transmissibility import band_edges_hz, band_means
from damperml.runs import read_run, write_run
from damperml.testing import make_synthetic_run

FS = 200.0


def _t(duration_s: float, fs: float = FS) -> np.ndarray:
    return np.arange(round(duration_s * fs)) / fs


def test_bin_axis_is_91_bins_of_0p22_hz_to_20p02():
    c = bin_centres_hz()
    assert c.shape == (91,)
    np.testing.assert_allclose(np.diff(c), 0.22)
    assert c[0] == pytest.approx(0.11) and c[-1] + 0.11 == pytest.approx(20.02)


def test_7hz_sine_lands_in_bin_31_with_power_a2_over_2():
    amplitude = 1.7
    x = amplitude * np.sin(2 * np.pi * 7.0 * _t(120.0))
    b = binned_psd(x, FS, normalise=False)
    band = b.values[:, 0] * BIN_WIDTH_HZ  # power per bin [(m/s^2)^2]
    assert int(np.argmax(band)) == math.floor(7.0 / 0.22) == 31
    # Hann leakage spreads the line over +-0.2 Hz (10 s segments): all of it within 29-33
    assert band[29:34].sum() == pytest.approx(amplitude**2 / 2, rel=2e-3)
    assert band.sum() == pytest.approx(amplitude**2 / 2, rel=2e-3)
    # far from the line only Hann side lobes and the detrended segments' DC remain
    assert band[:27].sum() + band[36:].sum() < 1e-4 * amplitude**2 / 2


def test_sine_at_bin_centre_stays_in_its_bin():
    # 7.15 Hz is 0.11 Hz from both edges of bin 32: the Hann main lobe (+-0.2 Hz) sits mostly
    # inside, and the line's power (A^2/2) is recovered from the bin and its neighbours
    x = 0.8 * np.sin(2 * np.pi * 32.5 * 0.22 * _t(100.0))
    band = binned_psd(x, FS, normalise=False).values[:, 0] * BIN_WIDTH_HZ
    assert int(np.argmax(band)) == 32
    assert band[32] > 0.6 * 0.32
    assert band[31:34].sum() == pytest.approx(0.32, rel=2e-3)


def test_parseval_binned_psd_sums_to_variance_of_band_limited_signal():
    rng = np.random.default_rng(1)
    t = _t(300.0)
    # random-phase sines in 0.5-19 Hz plus white noise low-passed at 12 Hz: no power >20 Hz
    f = rng.uniform(0.5, 19.0, 40)
    a = rng.uniform(0.1, 1.0, 40)
    x = (a[:, None] * np.sin(2 * np.pi * f[:, None] * t + rng.uniform(0, 6.3, 40)[:, None])).sum(0)
    sos = signal.butter(8, 12.0, fs=FS, output="sos")
    x += signal.sosfiltfilt(sos, rng.standard_normal(t.size))
    b = binned_psd(x, FS, normalise=False)
    assert b.values.sum() * BIN_WIDTH_HZ == pytest.approx(np.var(x), rel=0.01)


def test_welch_equals_scipy_welch():
    x = np.random.default_rng(2).standard_normal((7001, 3)).cumsum(axis=0)  # trended signal
    for detrend in ("linear", "constant", "none"):
        for segment_s in (10.0, 3.3, 50.0):
            ws = WelchSettings(segment_s=segment_s, detrend=detrend, overlap=0.5)
            f, p, info = welch_psd(x, FS, ws)
            f2, p2 = signal.welch(x, fs=FS, window="hann", nperseg=info["nperseg"],
                                  noverlap=info["noverlap"], nfft=info["nfft"],
                                  detrend=False if detrend == "none" else detrend, axis=0)
            np.testing.assert_allclose(f, f2, rtol=0, atol=1e-12)
            np.testing.assert_allclose(p, p2, rtol=1e-9, atol=1e-12 * p2.max())


def test_grid_divides_bins_exactly_at_200_hz():
    nfft = psd_nfft(200.0, 2000)
    assert nfft == 10000  # df = 0.02 Hz = 0.22 / 11
    f = np.arange(nfft // 2 + 1) * 200.0 / nfft
    counts = np.bincount(np.floor(f / 0.22 + 1e-9).astype(int))[:N_BINS]
    assert np.all(counts == 11)


def test_short_section_2_at_160_kmh_has_resolution_fs_over_n():
    n = int(280.0 / (160 / 3.6) * FS)  # section 2: 280 m at 160 km/h = 6.3 s
    x = np.random.default_rng(3).standard_normal((n, 36))
    b = binned_psd(x, FS)
    assert b.values.shape == (91, 36) and b.n_segments == 1
    assert b.resolution_hz == pytest.approx(FS / n) and b.resolution_hz < BIN_WIDTH_HZ
    assert b.channels == CHANNELS


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(min_value=400, max_value=4001),
    fs=st.sampled_from([100.0, 200.0, 256.0, 400.0, 333.0]),
    n_ch=st.integers(min_value=1, max_value=4),
    segment_s=st.sampled_from([2.0, 4.0, 10.0]),
    seed=st.integers(min_value=0, max_value=2**16),
)
def test_any_length_gives_full_finite_bins_and_binning_conserves_power(
    n, fs, n_ch, segment_s, seed
):
    x = np.random.default_rng(seed).standard_normal((n, n_ch))
    cfg = FeatureConfig(welch=WelchSettings(segment_s=segment_s), min_record_s=n / fs)
    b = binned_psd(x, fs, cfg, normalise=False)
    assert b.values.shape == (N_BINS, n_ch)
    assert np.all(np.isfinite(b.values)) and np.all(b.values > 0)
    # segments at least segment_s long (or the whole record) tiling it up to rounding
    assert b.nperseg >= min(round(segment_s * fs), n)
    hop = b.nperseg - math.floor(0.5 * b.nperseg)
    assert 0 <= n - ((b.n_segments - 1) * hop + b.nperseg) <= b.n_segments + 1
    assert b.resolution_hz == pytest.approx(fs / b.nperseg)
    f, p, info = welch_psd(x, fs, cfg.welch, max_freq_hz=20.5)
    keep = f < N_BINS * BIN_WIDTH_HZ - 1e-9
    counts = np.bincount(np.floor(f[keep] / BIN_WIDTH_HZ + 1e-9).astype(int), minlength=N_BINS)
    if np.all(counts == counts[0]):  # grid aligned with the bins: power conserved exactly
        np.testing.assert_allclose(b.values.sum(0) * BIN_WIDTH_HZ,
                                   p[keep].sum(0) * fs / info["nfft"], rtol=1e-10)
    assert counts.min() >= 1


def test_normalisation_invariant_to_scaling_a_signal():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((6000, 4)) + np.sin(2 * np.pi * 3.0 * _t(30.0))[:, None]
    scaled = x * np.array([1.0, 25.0, 1e-3, 1.0])
    for method in ("per_channel_max", "log10_standardised"):
        cfg = FeatureConfig(normalisation=method)
        np.testing.assert_allclose(binned_psd(scaled, FS, cfg).values,
                                   binned_psd(x, FS, cfg).values, rtol=1e-9, atol=1e-12)
    cfg = FeatureConfig(normalisation="matrix_max")
    np.testing.assert_allclose(binned_psd(7.5 * x, FS, cfg).values, binned_psd(x, FS, cfg).values,
                               rtol=1e-9)
    # matrix_max keeps the ratios between channels, so scaling one channel does change it
    assert not np.allclose(binned_psd(scaled, FS, cfg).values, binned_psd(x, FS, cfg).values)


def test_normalisations_closed_forms():
    v = np.abs(np.random.default_rng(5).standard_normal((91, 3))) + 0.01
    v[:, 2] = 0.0  # a dead channel stays zero
    p = normalise_psd(v, "per_channel_max")
    np.testing.assert_allclose(p[:, :2].max(axis=0), 1.0)
    np.testing.assert_allclose(p[:, :2] * v[:, :2].max(axis=0), v[:, :2])
    assert np.all(p[:, 2] == 0)
    assert normalise_psd(v, "matrix_max").max() == pytest.approx(1.0)
    z = normalise_psd(v, "log10_standardised")
    np.testing.assert_allclose(z[:, :2].mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(z[:, :2].std(axis=0), 1.0)
    with pytest.raises(ValueError, match="method"):
        normalise_psd(v, "zscore")


def test_bad_inputs_raise():
    x = np.zeros(1000)
    with pytest.raises(ValueError, match="min_record_s"):
        binned_psd(x[:300], FS)
    with pytest.raises(ValueError, match="Nyquist"):
        binned_psd(np.zeros(1000), 30.0)
    with pytest.raises(ValueError, match="NaN"):
        binned_psd(np.full(1000, np.nan), FS)
    with pytest.raises(ValueError, match=r"features: unknown key\(s\) \['normalization'\]"):
        FeatureConfig.from_mapping({"normalization": "per_channel_max"})
    with pytest.raises(ValueError, match="normalisation"):
        FeatureConfig.from_mapping({"normalisation": "max"})
    with pytest.raises(ValueError, match="overlap"):
        FeatureConfig.from_mapping({"welch": {"overlap": 1.0}})
    with pytest.raises(ValueError, match="no PSD sample"):
        bin_psd(np.array([0.0, 1.0, 2.0, 21.0]), np.ones((4, 1)))


@settings(max_examples=40, deadline=None)
@given(
    start=st.floats(0.0, 5000.0),
    length=st.floats(10.0, 4000.0),
    window=st.floats(50.0, 1000.0),
    overlap=st.sampled_from([0.0, 0.25, 0.5, 0.75]),
)
def test_windows_stay_in_their_section_and_are_evenly_spaced(start, length, window, overlap):
    ws = analysis_windows([(3, start, start + length)], WindowSettings(window, overlap))
    if length <= window:
        assert [(w.start_m, w.end_m) for w in ws] == [(start, start + length)]
        return
    hop = window * (1 - overlap)
    assert len(ws) == math.floor((length - window) / hop + 1e-9) + 1
    assert all(w.section == 3 for w in ws) and [w.window for w in ws] == list(range(len(ws)))
    assert ws[0].start_m >= start - 1e-6 and ws[-1].end_m <= start + length + 1e-6
    np.testing.assert_allclose([w.end_m - w.start_m for w in ws], window)
    np.testing.assert_allclose(np.diff([w.start_m for w in ws]), hop)
    # centred: equal margins at both ends
    assert ws[0].start_m - start == pytest.approx(start + length - ws[-1].end_m, abs=1e-6)


def test_run_features_one_matrix_per_section(tmp_path):
    arrays, meta = make_synthetic_run("r1", scenario="Sc4", category=2,
                                      damper_fractions={"1L": 0.1}, speed_kmh=160.0)
    meta.update(sensor_noise={"std_ms2": 0.05}, payload_factor=1.05, s_end_m=None)
    rec = read_run(write_run(tmp_path / "r1.npz", arrays, meta))
    X, rows = run_features(rec, FeatureConfig())
    assert rows[0]["sensor_noise_std_ms2"] == 0.05 and rows[0]["payload_factor"] == 1.05
    assert "s_end_m" not in rows[0] and "damper_fractions" not in rows[0]
    assert X.shape == (6, 91, 36)
    assert [r["section"] for r in rows] == [1, 2, 3, 4, 5, 6]
    assert rows[0]["fault_1L"] == 0.1 and rows[0]["fault_4R"] == 1.0
    np.testing.assert_allclose(X.max(axis=1), 1.0)  # every PSD maximum is 1 (study)
    # last channel: unit sine at 1 + 0.05 * 35 = 2.75 Hz (the maximum, bin 12) and the
    # category line 0.5 sin at 5 + 2.5 * 2 = 10 Hz (bin 45) with ~(0.5 / 1)^2 of its power
    assert int(np.argmax(X[0, :, -1])) == math.floor(2.75 / 0.22) == 12
    assert 0.1 < X[0, 45, -1] < 0.3 and X[0, 60:, -1].max() < 1e-2
    # a window matrix equals the features of the same samples computed directly
    d = rec.distance_m
    sel = (d >= 420.0) & (d < 560.0)
    np.testing.assert_allclose(X[2], binned_psd(rec.acc[sel], rec.fs_hz).values)
    Xw, rows_w = run_features(rec, {"windows": {"length_m": 100.0, "overlap": 0.5},
                                    "sections": [1, 2]})
    # 300 m in 100 m windows every 50 m: 5 windows; section 2 (120 m): 1
    assert [(r["section"], r["window"]) for r in rows_w] == [
        (1, 0), (1, 1), (1, 2), (1, 3), (1, 4), (2, 0)]
    assert Xw.shape == (6, 91, 36)


# --------------------------------------------------------------------------------------------
# Feature kinds (features.kind): psd (the study's), log_psd, transmissibility
# --------------------------------------------------------------------------------------------

FEATURE_ENTRIES = tuple(sorted(p.stem for p in (CONF_DIR / "features").glob("*.yaml")))
"""Every entry of the ``features`` group."""


def _features_cfg(*overrides: str) -> dict:
    return OmegaConf.to_container(compose_config(*overrides).features, resolve=True)


def _write(tmp_path, arrays, meta):
    return read_run(write_run(tmp_path / f"{meta['run_id']}.npz", arrays, meta))


def test_study_features_config_is_the_layout_of_the_study_datasets():
    # the manifest of study-v1 (and its content hash) holds exactly this dict: `kind: psd`
    # in conf/ changes nothing there
    cfg = FeatureConfig.from_mapping(_features_cfg("features=study"))
    assert cfg == FeatureConfig() and cfg.kind == "psd"
    assert cfg.to_dict() == {
        "bins": {"width_hz": 0.22, "count": 91},
        "welch": {"window": "hann", "segment_s": 10.0, "overlap": 0.5, "detrend": "linear"},
        "normalisation": "per_channel_max",
        "windows": {"length_m": None, "overlap": 0.5},
        "sections": None,
        "min_record_s": 2.0,
    }
    assert cfg.columns() == CHANNELS and np.array_equal(cfg.freqs_hz, bin_centres_hz())


def test_study_psd_of_a_run_is_the_per_channel_max_normalised_welch_psd(tmp_path):
    rec = _write(tmp_path, *make_synthetic_run("r1", speed_kmh=120.0))
    X, _ = run_features(rec, _features_cfg("features=study"))
    d = rec.distance_m
    seg = rec.acc[(d >= 700.0) & (d < 850.0)]  # section 5
    freqs, psd, _ = welch_psd(seg, FS, WelchSettings(), max_freq_hz=91.5 * 0.22)
    binned = bin_psd(freqs, psd)
    assert np.array_equal(X[4], binned / binned.max(axis=0))  # bit for bit


def test_log_psd_keeps_the_channels_relative_levels(tmp_path):
    arrays, meta = make_synthetic_run("r1", speed_kmh=100.0)
    base = _write(tmp_path, arrays, meta)
    weak = CHANNELS.index("frame_1L_z")  # a corner that moves half as much (amplitude)
    arrays = dict(arrays, acc=arrays["acc"] * np.where(np.arange(36) == weak, 0.5, 1.0))
    scaled = _write(tmp_path, arrays, dict(meta, run_id="r2"))
    cfg = _features_cfg("features=log_psd")
    X0, _ = run_features(base, cfg)
    X1, _ = run_features(scaled, cfg)
    # the weak channel drops by exactly log10(0.5^2) = -0.602, every other level stays
    assert X1.min() > -8.0  # above the floor everywhere
    np.testing.assert_allclose(X1[:, :, weak] - X0[:, :, weak], 2 * np.log10(0.5), atol=1e-9)
    others = np.arange(36) != weak
    np.testing.assert_allclose(X1[:, :, others], X0[:, :, others], atol=1e-9)
    # the study's per-channel maximum hides that channel's drop completely
    P0, _ = run_features(base, _features_cfg("features=study"))
    P1, _ = run_features(scaled, _features_cfg("features=study"))
    np.testing.assert_allclose(P1[:, :, weak], P0[:, :, weak], rtol=1e-9)
    # a common scale (a rougher track, another payload) changes no log level
    arrays = dict(arrays, acc=arrays["acc"] * 30.0)
    X2, _ = run_features(_write(tmp_path, arrays, dict(meta, run_id="r3")), cfg)
    np.testing.assert_allclose(X2, X1, atol=1e-9)
    # definition: log10 of the binned PSD relative to the matrix maximum, floored at 1e-8
    direct = binned_psd(base.acc[base.distance_m < 300.0], FS, normalise=False).values
    np.testing.assert_allclose(X0[0], np.log10(np.maximum(direct / direct.max(), 1e-8)),
                               atol=1e-12)
    assert X0.max() == 0.0 and X0.min() >= -8.0


def _sdof_transmissibility(f_hz: float, zeta: float):
    # base-excited mass-spring-damper, the shape of a primary suspension's transmissibility:
    # H(s) = (2 zeta w s + w^2) / (s^2 + 2 zeta w s + w^2), bilinear transform at FS
    w = 2 * np.pi * f_hz
    return signal.bilinear([2 * zeta * w, w * w], [1.0, 2 * zeta * w, w * w], FS)


def test_transmissibility_of_a_run_recovers_the_known_suspension_within_1_percent(tmp_path):
    sections = ((1, 0.0, 5000.0), (2, 5000.0, 10000.0))
    arrays, meta = make_synthetic_run("coach", speed_kmh=100.0, sections=sections)
    rng = np.random.default_rng(0)
    acc = arrays["acc"]
    filters = {"z": _sdof_transmissibility(6.0, 0.2), "y": _sdof_transmissibility(4.0, 0.3)}
    for d, (b, a) in filters.items():
        for w in WHEELS:
            x = rng.standard_normal(acc.shape[0])  # what the track puts into the axlebox
            acc[:, CHANNELS.index(f"axlebox_{w}_{d}")] = x
            acc[:, CHANNELS.index(f"frame_{w}_{d}")] = signal.lfilter(b, a, x)  # noise-free
    acc[:, CHANNELS.index("frame_2R_y")] *= 0.5  # a corner that transmits half as much
    rec = _write(tmp_path, arrays, meta)
    # 8 s segments: the resolution bias at the 6 Hz, zeta 0.2 resonance is 0.2 % (Bendat &
    # Piersol; 3.6 % with the default 2 s); 2000 m windows = 72 s = 17 segments
    cfg = _features_cfg("features=transmissibility", "features.welch.segment_s=8.0",
                        "features.min_record_s=12.0", "features.windows.length_m=2000.0")
    X, rows = run_features(rec, cfg)
    names = FeatureConfig.from_mapping(cfg).columns()
    col = {c: i for i, c in enumerate(names)}
    assert X.shape == (8, 20, 42) and len(rows) == 8  # 4 windows in each section
    assert {r["resolution_hz"] for r in rows} == {0.125}
    grid = np.arange(0.0, 20.0, 0.125)  # the features' grid: nfft = 1600 at 200 Hz
    for d, (b, a) in filters.items():
        exact = band_means(grid, np.abs(signal.freqz(b, a, worN=grid, fs=FS)[1]),
                           band_edges_hz(1.0, 20))
        assert exact.max() > 1.9  # the resonance is inside the bands
        for w in WHEELS:
            gain = 0.5 if (d, w) == ("y", "2R") else 1.0
            # above 1 Hz: [0, 1) Hz is biased by the per-segment linear detrend
            np.testing.assert_allclose(X[:, 1:, col[f"H_{d}_{w}"]],
                                       np.broadcast_to(gain * exact[1:], (len(rows), 19)),
                                       rtol=0.01)
            assert np.all(X[:, 1:, col[f"coh_{d}_{w}"]] > 0.99)  # a noise-free linear path
    # left over right of wheelset 2: log10(2) laterally, 0 vertically, to the 1 % of each H
    # (each corner has its own input, so the estimation errors do not cancel)
    np.testing.assert_allclose(X[:, :, col["lr_y_ws2"]], np.log10(2.0), atol=np.log10(1.02))
    np.testing.assert_allclose(X[:, :, col["lr_z_ws2"]], 0.0, atol=np.log10(1.02))


@pytest.mark.parametrize("entry", FEATURE_ENTRIES)
def test_every_features_entry_composes_and_builds_on_a_synthetic_run(entry, tmp_path):
    cfg_map = _features_cfg(f"features={entry}", "features.windows.length_m=100.0")
    cfg = FeatureConfig.from_mapping(cfg_map)
    assert cfg.kind in FEATURE_KINDS
    paths = []
    for k, (scenario, category) in enumerate((("Sc1", 0), ("Sc4", 2))):
        arrays, meta = make_synthetic_run(f"r{k}", scenario=scenario, category=category,
                                          speed_kmh=100.0, seed=k)
        paths.append(write_run(tmp_path / f"r{k}.npz", arrays, meta))
    X, rows = run_features(read_run(paths[0]), cfg_map)
    # 100 m windows every 50 m in sections of 300, 120, 140, 140, 150, 150 m: 5+1+1+1+2+2
    assert X.shape == (12, cfg.n_bins, len(cfg.columns())) and len(rows) == 12
    assert np.all(np.isfinite(X))
    ds_dir = build_dataset(paths, cfg_map, "v1", tmp_path / "features")
    ds = load_dataset(tmp_path / "features", "v1")
    assert ds.X.shape == (24, cfg.n_bins, len(cfg.columns()))
    assert ds.channels == cfg.columns() and np.array_equal(ds.freqs_hz, cfg.freqs_hz)
    manifest = json.loads((ds_dir / "manifest.json").read_text())
    assert manifest["features_config"] == cfg.to_dict()  # the manifest records the feature set
    assert FeatureConfig.from_mapping(manifest["features_config"]) == cfg


def test_transmissibility_dataset_round_trips_with_its_column_names(tmp_path):
    arrays, meta = make_synthetic_run("r0", speed_kmh=100.0)
    path = write_run(tmp_path / "r0.npz", arrays, meta)
    cfg_map = _features_cfg("features=transmissibility", "features.windows.length_m=100.0")
    build_dataset([path], cfg_map, "t1", tmp_path / "features")
    ds = load_dataset(tmp_path / "features", "t1")
    assert ds.channels == FeatureConfig.from_mapping(cfg_map).columns()
    assert ds.X.shape == (12, 20, 42)


@pytest.mark.parametrize(
    ("mapping", "message"),
    [
        ({"kind": "spectrogram"}, "kind = 'spectrogram'"),
        ({"kind": "log_psd", "normalisation": "per_channel_max"},
         "normalisation = 'per_channel_max' with kind = 'log_psd'"),
        ({"log_psd": {"floor": 1e-6}}, "log_psd settings are given but kind = 'psd'"),
        ({"kind": "log_psd", "transmissibility": {"ratios": False}},
         "transmissibility settings are given but kind = 'log_psd'"),
        ({"kind": "log_psd", "log_psd": {"floor": 0.0}}, "log_psd.floor = 0.0"),
        ({"kind": "log_psd", "log_psd": {"reference": "channel_max"}},
         "log_psd.reference = 'channel_max'"),
        ({"kind": "log_psd", "log_psd": {"flor": 1e-6}}, "flor"),
        ({"kind": "transmissibility", "transmissibility": {"coherence": "yes"}},
         "transmissibility.coherence = 'yes'"),
        ({"kind": "transmissibility", "welch": {"segment_s": 2.0}, "min_record_s": 2.0},
         r"min_record_s = 2.0 with kind = 'transmissibility': expected >= .* = 3 s"),
    ],
)
def test_bad_feature_kinds_and_settings_are_named(mapping, message):
    with pytest.raises(ValueError, match=message):
        FeatureConfig.from_mapping(mapping)


def test_feature_kinds_round_trip_through_their_dicts():
    for cfg in (FeatureConfig(kind="log_psd", log_psd=LogPSDSettings(floor=1e-6)),
                FeatureConfig(kind="transmissibility", bin_width_hz=1.0, n_bins=20,
                              welch=WelchSettings(segment_s=2.0), min_record_s=3.0,
                              transmissibility=TransmissibilitySettings(coherence=False))):
        d = cfg.to_dict()
        assert d["kind"] == cfg.kind and cfg.kind in d and "normalisation" not in d
        assert FeatureConfig.from_mapping(d) == cfg
    assert FeatureConfig(kind="transmissibility", min_record_s=30.0).columns()[16] == "coh_z_1L"
    no_coherence = FeatureConfig(kind="transmissibility", min_record_s=30.0,
                                 transmissibility=TransmissibilitySettings(coherence=False))
    assert len(no_coherence.columns()) == 26


def test_transmissibility_needs_the_channels_in_their_order():
    acc = np.random.default_rng(0).standard_normal((2000, 36))
    cfg = FeatureConfig(kind="transmissibility", bin_width_hz=1.0, n_bins=20,
                        welch=WelchSettings(segment_s=2.0), min_record_s=3.0)
    with pytest.raises(ValueError, match="CHANNELS in that order"):
        window_features(acc, FS, cfg, channels=CHANNELS[::-1])
