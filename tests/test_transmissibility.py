"""Axlebox-to-frame transmissibility features: known systems, coherence theory, ratios."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy import signal

from damperml.channels import CHANNELS, DIRECTIONS, WHEELS
from damperml.ml.transmissibility import (
    DEFAULT_BAND_EDGES_HZ,
    TRANSMISSIBILITY_FLOOR,
    band_edges_hz,
    band_means,
    h1_estimate,
    log10_psd,
    transmissibility_columns,
    transmissibility_features,
)

FS = 200.0
AXLEBOX = [CHANNELS.index(f"axlebox_{w}_{d}") for d in DIRECTIONS for w in WHEELS]
FRAME = [CHANNELS.index(f"frame_{w}_{d}") for d in DIRECTIONS for w in WHEELS]
ABOVE_1HZ = slice(1, None)  # default bands: [0, 1) Hz is biased by the per-segment detrend
LOWPASS_FIR = signal.firwin(9, 12.0, fs=FS)  # short impulse response (4-sample delay)


def _coach_signals(duration_s: float, taps: np.ndarray, noise_std: float = 0.0,
                   seed: int = 0) -> np.ndarray:
    """(n, 36) record: white axleboxes, each frame = FIR(axlebox) + white noise."""
    rng = np.random.default_rng(seed)
    acc = np.zeros((int(duration_s * FS), len(CHANNELS)))
    acc[:, AXLEBOX] = rng.standard_normal((acc.shape[0], len(AXLEBOX)))
    acc[:, FRAME] = signal.lfilter(taps, 1.0, acc[:, AXLEBOX], axis=0)
    acc[:, FRAME] += noise_std * rng.standard_normal((acc.shape[0], len(FRAME)))
    acc[:, 32:] = rng.standard_normal((acc.shape[0], 4))  # carbody: not used
    return acc


def _fir_band_means(taps: np.ndarray, edges, fn) -> np.ndarray:
    # analytic |H| of the FIR on the grid the default features use (0.25 Hz, see nfft rule)
    f = np.arange(0.0, edges[-1], 0.25)
    _, h = signal.freqz(taps, 1.0, worN=f, fs=FS)
    return band_means(f, fn(h), edges)


def _column(names: tuple[str, ...], name: str) -> int:
    return names.index(name)


# --------------------------------------------------------------------------------------------
# Column naming
# --------------------------------------------------------------------------------------------


def test_columns_are_named_per_corner_direction_wheelset_and_bogie():
    names = transmissibility_columns()
    assert len(names) == len(set(names)) == 42
    assert names[:8] == tuple(f"H_z_{w}" for w in WHEELS)
    assert names[8:16] == tuple(f"H_y_{w}" for w in WHEELS)
    assert names[16] == "coh_z_1L" and names[31] == "coh_y_4R"
    assert names[32:] == ("lr_z_ws1", "lr_z_ws2", "lr_z_ws3", "lr_z_ws4",
                          "lr_y_ws1", "lr_y_ws2", "lr_y_ws3", "lr_y_ws4", "lt_z", "lt_y")
    assert len(transmissibility_columns(coherence=False)) == 26
    assert transmissibility_columns(coherence=False, ratios=False) == names[:16]
    assert transmissibility_columns(ratios=False) == names[:32]


def test_feature_shape_follows_bands_and_flags():
    acc = _coach_signals(20.0, LOWPASS_FIR, noise_std=0.1)
    values, names = transmissibility_features(acc, FS, bands_hz=band_edges_hz(0.22, 91))
    assert values.shape == (91, 42) and names == transmissibility_columns()
    values, names = transmissibility_features(acc, FS, coherence=False, ratios=False)
    assert values.shape == (len(DEFAULT_BAND_EDGES_HZ) - 1, 16)
    assert np.all(np.isfinite(values))


# --------------------------------------------------------------------------------------------
# H1 and coherence against known systems
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("detrend", "window", "nfft", "overlap", "segments"),
    [("linear", "hann", 800, 0.5, 14), ("constant", "hamming", 801, 0.25, 9),
     ("none", "boxcar", 400, 0.0, 7)],
)
def test_cross_spectra_equal_scipy_csd_and_welch(detrend, window, nfft, overlap, segments):
    # even and odd FFT lengths (the Nyquist line), every detrend, several windows
    rng = np.random.default_rng(3)
    x = rng.standard_normal((3000, 3)).cumsum(axis=0)  # drifting: the detrend matters
    y = signal.lfilter([0.3, 0.4, 0.2], [1.0, -0.5], x, axis=0) + rng.standard_normal(x.shape)
    r = h1_estimate(x, y, FS, segment_s=2.0, overlap=overlap, detrend=detrend,
                           window=window, nfft=nfft)
    noverlap = int(overlap * 400)
    kw = {"fs": FS, "window": window, "nperseg": 400, "noverlap": noverlap, "nfft": nfft,
          "detrend": False if detrend == "none" else detrend, "axis": 0}
    f, pxy = signal.csd(x, y, **kw)
    _, pxx = signal.welch(x, **kw)
    _, pyy = signal.welch(y, **kw)
    np.testing.assert_allclose(r.freqs_hz, f)
    np.testing.assert_allclose(r.h1, pxy / pxx, rtol=1e-10, atol=0)
    np.testing.assert_allclose(r.coherence, np.abs(pxy) ** 2 / (pxx * pyy), rtol=1e-10)
    assert (r.nperseg, r.noverlap, r.nfft, r.n_segments) == (400, noverlap, nfft, segments)
    cut = h1_estimate(x, y, FS, segment_s=2.0, overlap=overlap, detrend=detrend,
                             window=window, nfft=nfft, max_freq_hz=20.0)
    keep = f < 20.0
    np.testing.assert_allclose(cut.h1, (pxy / pxx)[keep], rtol=1e-10, atol=0)


def test_h1_recovers_second_order_transmissibility_within_1_percent():
    # base-excited mass-spring-damper (the primary suspension's shape):
    # H(s) = (2 zeta w s + w^2) / (s^2 + 2 zeta w s + w^2), 6 Hz, zeta = 0.2, discretised
    # with the bilinear transform; its exact response is freqz of the same filter
    w, zeta = 2 * np.pi * 6.0, 0.2
    b, a = signal.bilinear([2 * zeta * w, w * w], [1.0, 2 * zeta * w, w * w], FS)
    x = np.random.default_rng(0).standard_normal(int(600 * FS))
    y = signal.lfilter(b, a, x)
    # 8 s segments: the resolution bias at the resonance, ~(1.5 fs / nperseg / (2 zeta f))^2
    # / 3 (Bendat & Piersol), is 0.2 % (3.6 % with 2 s segments)
    r = h1_estimate(x, y, FS, segment_s=8.0, nfft=1600, max_freq_hz=20.0)
    _, h_true = signal.freqz(b, a, worN=r.freqs_hz, fs=FS)
    edges = band_edges_hz(1.0, 19, start_hz=1.0)
    estimate = band_means(r.freqs_hz, np.abs(r.h1[:, 0]), edges)
    exact = band_means(r.freqs_hz, np.abs(h_true), edges)
    assert exact.max() > 2.5  # the resonance is inside the tested range
    np.testing.assert_allclose(estimate, exact, rtol=0.01)


def test_default_features_recover_fir_response_within_1_percent_on_every_corner():
    acc = _coach_signals(300.0, LOWPASS_FIR)
    values, _ = transmissibility_features(acc, FS)
    exact = _fir_band_means(LOWPASS_FIR, DEFAULT_BAND_EDGES_HZ, np.abs)
    assert exact.max() - exact.min() > 0.3  # a response that varies over the bands
    np.testing.assert_allclose(values[ABOVE_1HZ, :16],
                               np.broadcast_to(exact[ABOVE_1HZ, None], (19, 16)), rtol=0.01)


def test_coherence_is_one_for_noise_free_linear_systems():
    x = np.random.default_rng(1).standard_normal((40_000, 2))
    gain = h1_estimate(x, x * [-2.5, 0.1], FS)
    np.testing.assert_allclose(gain.coherence, 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.abs(gain.h1[:, 0]), 2.5, rtol=1e-12)
    np.testing.assert_allclose(np.abs(gain.h1[:, 1]), 0.1, rtol=1e-12)
    acc = _coach_signals(300.0, LOWPASS_FIR)
    values, names = transmissibility_features(acc, FS)
    coherence = values[:, 16:32]
    assert names[16].startswith("coh_") and names[31].startswith("coh_")
    assert np.all(coherence <= 1.0)
    # an impulse response of 9 taps in 400-sample segments loses ~1.5e-3 to the segment
    # edges (the part of each frame segment driven by axlebox samples before the segment)
    assert np.all(coherence[ABOVE_1HZ] > 0.998)
    assert np.all(coherence[0] > 0.97)  # [0, 1) Hz: the per-segment linear detrend


def test_coherence_drops_with_output_noise_as_predicted_and_h1_stays_unbiased():
    # y = h * x + n: gamma^2 = |H|^2 S_xx / (|H|^2 S_xx + S_nn) = |H|^2 / (|H|^2 + sigma^2)
    # for white x of unit variance and white n of variance sigma^2 (both S = 2 var / fs)
    sigma = 0.6
    acc = _coach_signals(900.0, LOWPASS_FIR, noise_std=sigma, seed=2)
    values, _ = transmissibility_features(acc, FS)
    predicted = _fir_band_means(LOWPASS_FIR, DEFAULT_BAND_EDGES_HZ,
                                lambda h: np.abs(h) ** 2 / (np.abs(h) ** 2 + sigma**2))
    assert predicted.max() < 0.75 and predicted.min() > 0.5  # far from 1: a real drop
    mean_over_corners = values[:, 16:32].mean(axis=1)
    np.testing.assert_allclose(mean_over_corners[ABOVE_1HZ], predicted[ABOVE_1HZ], atol=0.015)
    assert abs(np.mean(mean_over_corners[ABOVE_1HZ] - predicted[ABOVE_1HZ])) < 0.005
    # H1 is unbiased by output noise (sqrt(P_yy / P_xx) would be ~20 % high here)
    exact = _fir_band_means(LOWPASS_FIR, DEFAULT_BAND_EDGES_HZ, np.abs)
    np.testing.assert_allclose(values[ABOVE_1HZ, :16].mean(axis=1), exact[ABOVE_1HZ],
                               rtol=0.015)


def test_dead_axlebox_gives_zero_transmissibility_and_finite_ratios():
    acc = _coach_signals(20.0, LOWPASS_FIR)
    acc[:, CHANNELS.index("axlebox_2R_z")] = 0.0
    values, names = transmissibility_features(acc, FS)
    assert np.all(values[:, _column(names, "H_z_2R")] == 0.0)
    assert np.all(values[:, _column(names, "coh_z_2R")] == 0.0)
    np.testing.assert_allclose(values[ABOVE_1HZ, _column(names, "lr_z_ws2")],
                               np.log10(values[ABOVE_1HZ, _column(names, "H_z_2L")]
                                        / TRANSMISSIBILITY_FLOOR))


# --------------------------------------------------------------------------------------------
# Ratios and invariances
# --------------------------------------------------------------------------------------------


def _identical_corners(duration_s: float = 60.0) -> np.ndarray:
    """All 8 corners of a direction see the same axlebox and frame signal."""
    rng = np.random.default_rng(4)
    n = int(duration_s * FS)
    acc = rng.standard_normal((n, len(CHANNELS)))
    for d in DIRECTIONS:
        x = rng.standard_normal(n)
        y = signal.lfilter(LOWPASS_FIR, 1.0, x) + 0.3 * rng.standard_normal(n)
        for w in WHEELS:
            acc[:, CHANNELS.index(f"axlebox_{w}_{d}")] = x
            acc[:, CHANNELS.index(f"frame_{w}_{d}")] = y
    return acc


def test_ratios_are_zero_for_identical_corners():
    values, names = transmissibility_features(_identical_corners(), FS)
    ratio_columns = [i for i, c in enumerate(names) if c.startswith(("lr_", "lt_"))]
    assert len(ratio_columns) == 10
    np.testing.assert_allclose(values[:, ratio_columns], 0.0, atol=1e-12)


def test_scaling_one_frame_moves_only_its_ratios_by_log10_of_the_gain():
    acc = _identical_corners()
    base, names = transmissibility_features(acc, FS)
    g = 0.6  # e.g. a corner that transmits 40 % less
    acc[:, CHANNELS.index("frame_1L_z")] *= g
    values, _ = transmissibility_features(acc, FS)
    col = {c: i for i, c in enumerate(names)}
    np.testing.assert_allclose(values[:, col["H_z_1L"]], g * base[:, col["H_z_1L"]],
                               rtol=1e-12)
    np.testing.assert_allclose(values[:, col["lr_z_ws1"]], np.log10(g), rtol=1e-12)
    # the leading bogie's mean transmissibility is (g + 3) / 4 of the trailing one's
    np.testing.assert_allclose(values[:, col["lt_z"]], np.log10((g + 3) / 4), rtol=1e-12)
    # a gain changes no coherence, and nothing of the other wheelsets or of the lateral
    unchanged = [i for c, i in col.items() if c not in ("H_z_1L", "lr_z_ws1", "lt_z")]
    np.testing.assert_allclose(values[:, unchanged], base[:, unchanged], rtol=1e-12,
                               atol=1e-12)


def test_transmissibility_ignores_the_excitation_level():
    # a rougher track scales axlebox and frame together: H, coherence and ratios stay,
    # where every PSD would scale by the square of the factor
    acc = _coach_signals(60.0, LOWPASS_FIR, noise_std=0.3)
    base, _ = transmissibility_features(acc, FS)
    scaled, _ = transmissibility_features(7.0 * acc, FS)
    np.testing.assert_allclose(scaled, base, rtol=1e-10, atol=1e-12)


def test_scaling_an_axlebox_moves_its_ratio_the_other_way():
    acc = _identical_corners()
    acc[:, CHANNELS.index("axlebox_3R_y")] *= 2.0
    values, names = transmissibility_features(acc, FS)
    np.testing.assert_allclose(values[:, _column(names, "lr_y_ws3")], np.log10(2.0),
                               rtol=1e-12)


# --------------------------------------------------------------------------------------------
# Bands
# --------------------------------------------------------------------------------------------


def test_band_means_put_edge_points_in_the_band_that_starts_there():
    f = np.arange(0.0, 3.0, 0.25)
    v = np.column_stack([f, np.ones_like(f)])
    m = band_means(f, v, [0.0, 1.0, 2.5])
    np.testing.assert_allclose(m[:, 0], [0.375, np.mean(np.arange(1.0, 2.5, 0.25))])
    np.testing.assert_allclose(m[:, 1], 1.0)


def test_band_means_reject_an_empty_band():
    with pytest.raises(ValueError, match=r"bands \[1\] of bands_hz hold no grid point"):
        band_means(np.arange(0.0, 3.0, 0.5), np.ones(6), [0.0, 1.1, 1.3, 3.0])


def test_grid_puts_at_least_4_points_in_the_narrowest_band():
    # 0.22 Hz bins with 2 s segments (true resolution 0.5 Hz): zero-padded to 0.05 Hz
    acc = _coach_signals(10.0, LOWPASS_FIR, noise_std=0.1)
    values, _ = transmissibility_features(acc, FS, bands_hz=[0.0, 0.22, 0.44, 5.0])
    assert values.shape == (3, 42)


# --------------------------------------------------------------------------------------------
# Input validation
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("acc", "kwargs", "message"),
    [
        (np.zeros((2000, 35)), {}, r"acc has shape \(2000, 35\); expected \(n, 36\)"),
        (np.zeros(2000), {}, r"acc has shape \(2000,\)"),
        (None, {"fs_hz": 0.0}, r"fs_hz = 0.0; expected a finite sampling rate > 0"),
        (None, {"fs_hz": float("nan")}, r"fs_hz = nan"),
        (None, {"bands_hz": [0.0, 50.0, 120.0]},
         r"last edge 120.0 Hz is above the Nyquist frequency 100.0 Hz"),
        (None, {"bands_hz": [0.0, 2.0, 2.0]}, r"expected strictly increasing edges"),
        (None, {"bands_hz": [-1.0, 2.0]}, r"expected finite edges >= 0 Hz"),
        (None, {"bands_hz": [5.0]}, r"bands_hz has shape \(1,\)"),
        (None, {"segment_s": 12.0},
         r"segment_s = 12.0 \(2400 samples\) is longer than the record \(2000 samples"),
        (None, {"segment_s": 0.0}, r"segment_s = 0.0; expected a finite length > 0"),
        (None, {"overlap": 1.0}, r"overlap = 1.0; expected in \[0, 1\)"),
        (None, {"detrend": "quadratic"}, r"detrend = 'quadratic'; expected one of"),
    ],
)
def test_bad_inputs_are_rejected_with_the_parameter_and_value(acc, kwargs, message):
    if acc is None:
        acc = np.random.default_rng(0).standard_normal((2000, 36))
    kwargs = {"fs_hz": FS, **kwargs}
    with pytest.raises(ValueError, match=message):
        transmissibility_features(acc, kwargs.pop("fs_hz"), **kwargs)


def test_non_finite_sample_is_reported_with_its_channel():
    acc = np.random.default_rng(0).standard_normal((2000, 36))
    acc[17, CHANNELS.index("frame_2L_y")] = np.nan
    with pytest.raises(ValueError, match=r"1 NaN or inf samples \(first at sample 17, "
                                         r"channel frame_2L_y\)"):
        transmissibility_features(acc, FS)


def test_h1_estimate_rejects_mismatched_pairs_and_short_fft():
    x = np.zeros((1000, 3))
    with pytest.raises(ValueError, match=r"inputs has shape \(1000, 3\) and outputs "
                                         r"\(1000, 2\)"):
        h1_estimate(x, np.zeros((1000, 2)), FS)
    with pytest.raises(ValueError, match=r"nfft = 100; expected >= the segment length 400"):
        h1_estimate(x, x, FS, nfft=100)


def test_band_edges_reject_bad_width_and_count():
    with pytest.raises(ValueError, match=r"width_hz = -1.0"):
        band_edges_hz(-1.0, 5)
    with pytest.raises(ValueError, match=r"n_bands = 0"):
        band_edges_hz(1.0, 0)


# --------------------------------------------------------------------------------------------
# Log-level PSD
# --------------------------------------------------------------------------------------------


def test_log10_psd_keeps_relative_channel_levels_and_ignores_a_common_scale():
    rng = np.random.default_rng(5)
    psd = rng.uniform(0.1, 1.0, (91, 36))
    psd[:, 3] = 100.0 * psd[:, 2]  # channel 3: 10x the amplitude of channel 2
    level = log10_psd(psd)
    np.testing.assert_allclose(level[:, 3] - level[:, 2], 2.0, rtol=1e-12)
    assert level.max() == 0.0
    np.testing.assert_allclose(log10_psd(1e-4 * psd), level, atol=1e-12)
    np.testing.assert_allclose(log10_psd(psd, reference="none"), np.log10(psd), rtol=1e-12)


def test_log10_psd_floors_zeros_and_works_on_stacks():
    stack = np.zeros((2, 3, 4))
    stack[0, 0, 0] = 5.0
    stack[0, 1, 1] = 5e-20
    level = log10_psd(stack, floor=1e-8)
    assert level[0, 0, 0] == 0.0 and level[0, 1, 1] == -8.0
    np.testing.assert_allclose(level[1], -8.0)  # an all-zero matrix: the floor everywhere


def test_log10_psd_rejects_negative_values_and_unknown_reference():
    with pytest.raises(ValueError, match="negative, NaN or inf"):
        log10_psd(-np.ones((3, 2)))
    with pytest.raises(ValueError, match=r"reference = 'channel_max'"):
        log10_psd(np.ones((3, 2)), reference="channel_max")
    with pytest.raises(ValueError, match=r"floor = 0.0"):
        log10_psd(np.ones((3, 2)), floor=0.0)


# --------------------------------------------------------------------------------------------
# Speed
# --------------------------------------------------------------------------------------------


def test_speed_of_a_full_run():
    # the 7725 m study track at 160 km/h: 173.8 s = 34763 samples x 36 channels at 200 Hz
    n = int(7725.0 / (160.0 / 3.6) * FS)
    acc = np.random.default_rng(6).standard_normal((n, len(CHANNELS)))
    transmissibility_features(acc[:4000], FS)  # warm-up (imports, FFT plans)
    t0 = time.perf_counter()
    values, _ = transmissibility_features(acc, FS)
    elapsed = time.perf_counter() - t0
    print(f"transmissibility_features of {n} x 36 samples: {elapsed * 1e3:.0f} ms")
    assert values.shape == (20, 42)
