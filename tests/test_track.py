"""Tests of damperml.sim.track: layout geometry (Tab. 2), sections, German spectrum synthesis."""

from __future__ import annotations

import copy
from itertools import pairwise

import numpy as np
import pytest
from conftest import compose_config
from hypothesis import given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf
from scipy.integrate import cumulative_trapezoid, quad
from scipy.signal import welch

from damperml.io import CONF_DIR
from damperml.sim.irregularity import (
    PAPER_TAB3,
    PAPER_TAB4,
    PROFILE_CHANNELS,
    GermanSpectrum,
    TrackIrregularities,
    compare_with_paper,
    expected_window_std,
    irregularity_statistics,
    load_irregularities,
    wavelength_band_statistics,
)
from damperml.sim.track import TrackLayout, load_track, plot_layout

# Circular curves of Tab. 2: (start, end, radius, cant).
TAB2_CURVES = [
    (186.595, 1754.47, 600.0, 0.15),
    (2018.97, 2052.53, 800.0, 0.09),
    (2261.13, 2410.02, 700.0, 0.115),
    (3165.863, 6347.747, 900.0, 0.10),
]
TAB2_TANGENTS = [(0.0, 56.595), (1884.47, 1938.97), (2132.53, 2159.93), (2511.22, 3045.863),
                 (6467.747, 7725.0)]
PAPER_SECTIONS = [(1, 0, 1861), (2, 1862, 2141), (3, 2142, 2527), (4, 2528, 3031),
                  (5, 3032, 6483), (6, 6484, 7725)]


@pytest.fixture(scope="module")
def zmigrod() -> TrackLayout:
    return load_track("zmigrod")


@pytest.fixture(scope="module")
def zmigrod_cfg() -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / "track" / "zmigrod.yaml"))


@pytest.fixture(scope="module")
def long_profile():
    """400 km of one realisation at 0.5 m (Nyquist wavelength 1 m), z_left and y_right."""
    irr = TrackIrregularities(seed=3)
    s = np.arange(0.0, 400e3, 0.5)
    return irr, s, irr.evaluate(s, channels=("z_left", "y_right"))


# ---------------------------------------------------------------- configs compose with Hydra


def test_root_config_composes_track_and_irregularity():
    cfg = compose_config("track=s_curve", "irregularity=german_low")
    layout = TrackLayout.from_config(cfg.track)
    irr = TrackIrregularities.from_config(cfg.irregularity, seed=5)
    assert layout.name == "s_curve" and layout.length_m == pytest.approx(100.0)
    assert irr.spectrum.a_vertical == pytest.approx(4.032e-7) and irr.seed == 5
    assert irr.n_harmonics == 200 and irr.wavelength_min_m == 5.0 and irr.wavelength_max_m == 1000.0
    assert irr.harmonics_per_decade == 87.0


# ---------------------------------------------------------------- layout: Tab. 2


def test_circular_curves_have_tab2_radius_and_cant(zmigrod):
    for start, end, radius, cant in TAB2_CURVES:
        s = np.linspace(start + 1e-3, end - 1e-3, 50)
        k, c = zmigrod.curvature(s), zmigrod.cant(s)
        assert np.allclose(np.abs(k), 1.0 / radius, rtol=1e-12)
        assert np.allclose(np.abs(c), cant, rtol=1e-12)
        # cant is signed with the curvature: outer rail higher
        assert np.all(np.sign(c) == np.sign(k))
    for start, end in TAB2_TANGENTS:
        s = np.linspace(start, end, 20)
        assert np.all(zmigrod.curvature(s) == 0) and np.all(zmigrod.cant(s) == 0)


def test_curvature_and_cant_are_continuous_at_every_boundary(zmigrod):
    eps = 1e-7
    inner = zmigrod.boundaries_m[1:-1]
    for f in (zmigrod.curvature, zmigrod.cant):
        jump = np.abs(f(inner + eps) - f(inner - eps))
        # the steepest ramp of Tab. 2 is 0.15 m over 130 m / 1/700 per 101.2 m
        assert jump.max() < 1e-8


def test_transitions_are_linear_between_their_neighbours(zmigrod):
    for e_prev, e, e_next in zip(zmigrod.elements, zmigrod.elements[1:], zmigrod.elements[2:]):
        if e.kind != "transition":
            continue
        u = np.linspace(0, 1, 11)
        s = e.start_m + u * e.length_m
        expected = e_prev.curvature + u * (e_next.curvature - e_prev.curvature)
        assert np.allclose(zmigrod.curvature(s), expected, atol=1e-15)
        expected_cant = e_prev.signed_cant_m + u * (e_next.signed_cant_m - e_prev.signed_cant_m)
        assert np.allclose(zmigrod.cant(s), expected_cant, atol=1e-15)


def test_heading_is_the_integral_of_curvature_and_the_loop_closes(zmigrod):
    s = np.linspace(0, zmigrod.length_m, 400_001)
    numeric = cumulative_trapezoid(zmigrod.curvature(s), s, initial=0.0)
    assert np.max(np.abs(numeric - zmigrod.heading(s))) < 1e-6
    # Our choice of curve directions makes Zmigrod a closed loop (one full left turn).
    plan = zmigrod.plan(step_m=0.5)
    assert plan["heading"][-1] == pytest.approx(2 * np.pi, abs=2e-3)
    assert np.hypot(plan["x"][-1], plan["y"][-1]) < 1.0
    # plan steps have unit speed: the integrated path length equals the track length
    path = np.sum(np.hypot(np.diff(plan["x"]), np.diff(plan["y"])))
    assert path == pytest.approx(zmigrod.length_m, rel=1e-6)


def test_plan_of_a_single_circular_curve_is_a_circle():
    layout = TrackLayout([{"type": "curve", "start_m": 0, "end_m": 300, "radius_m": 200,
                           "cant_m": 0.1, "direction": "right"}])
    p = layout.plan(step_m=0.1)
    # centre of a right-hand curve starting at the origin heading +x is (0, -R)
    assert np.allclose(np.hypot(p["x"], p["y"] + 200.0), 200.0, atol=1e-4)
    assert np.all(layout.cant(p["s"]) == -0.1)


def test_s_curve_is_two_reverse_r150_curves():
    layout = load_track("s_curve")
    assert layout.length_m == pytest.approx(100.0)
    curves = [e for e in layout.elements if e.kind == "curve"]
    assert [e.radius_m for e in curves] == [150.0, 150.0]
    assert curves[0].curvature == -curves[1].curvature != 0
    inner = layout.boundaries_m[1:-1]
    assert np.max(np.abs(layout.curvature(inner + 1e-7) - layout.curvature(inner - 1e-7))) < 1e-8
    # reverse curves: the track ends parallel to where it started
    assert layout.heading(100.0) == pytest.approx(0.0, abs=1e-12)


def test_layout_figure_has_plan_curvature_and_cant(zmigrod):
    fig = plot_layout(zmigrod, step_m=5.0)
    assert len(fig.axes) == 3
    ys = fig.axes[1].lines[0].get_ydata()
    assert np.max(np.abs(ys)) == pytest.approx(1e3 / 600, rel=1e-9)


# ---------------------------------------------------------------- sections


def test_sections_tile_the_track_without_gaps(zmigrod):
    secs = zmigrod.sections
    assert [(s.number, s.start_m, s.nominal_end_m) for s in secs] == [
        (n, float(a), float(b)) for n, a, b in PAPER_SECTIONS
    ]
    assert secs[0].start_m == 0.0 and secs[-1].end_m == zmigrod.length_m
    for a, b in pairwise(secs):
        assert a.end_m == b.start_m  # half-open [start, next start)
        assert 0 <= a.end_m - a.nominal_end_m <= 1.0  # the paper's 1 m gaps, no more
    s = np.linspace(0, zmigrod.length_m, 77_251)
    number = zmigrod.section_of(s)
    assert np.all(np.diff(number) >= 0) and set(number) == {1, 2, 3, 4, 5, 6}
    for sec in secs:
        lo, hi = zmigrod.section_bounds(sec.number)
        inside = (s >= lo) & ((s < hi) | (sec.number == 6))
        assert np.all(number[inside] == sec.number)
    assert zmigrod.section_of(1861.5) == 1 and zmigrod.section_of(1862.0) == 2
    assert zmigrod.section_of(7725.0) == 6


@settings(max_examples=50, deadline=None)
@given(st.floats(min_value=0.0, max_value=7725.0))
def test_every_distance_is_in_exactly_one_section(s):
    layout = load_track("zmigrod")
    last = layout.sections[-1]
    owners = [sec.number for sec in layout.sections
              if sec.start_m <= s < sec.end_m or (s == layout.length_m and sec is last)]
    assert owners == [int(layout.section_of(s))]


# ---------------------------------------------------------------- bad layouts


def _mutated(cfg: dict, fn) -> dict:
    cfg = copy.deepcopy(cfg)
    fn(cfg)
    return cfg


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda c: c["elements"][2].update(radius_m=0.0), r"elements\[2\]\.radius_m = 0\.0"),
        (lambda c: c["elements"][2].update(radius_m=-600.0), r"radius_m = -600\.0"),
        (lambda c: c["elements"][3].update(start_m=1700.0),
         r"elements\[3\]\.start_m = 1700\.0.*overlap"),
        (lambda c: c["elements"][3].update(start_m=1760.0),
         r"elements\[3\]\.start_m = 1760\.0.*gap"),
        (lambda c: c["elements"].reverse(), r"elements\[0\]\.start_m"),
        (lambda c: c["elements"][2].update(direction="up"), r"direction = 'up'"),
        (lambda c: c["elements"][2].update(cant_m=-0.1), r"cant_m = -0\.1"),
        (lambda c: c.update(length_m=8000.0), r"length_m = 8000\.0"),
        (lambda c: c["sections"][5].update(end_m=8000.0), r"end_m = 8000\.0"),
        (lambda c: c["sections"][3].update(start_m=9000.0), r"start_m = 9000\.0.*outside"),
        (lambda c: c["sections"][2].update(start_m=2000.0), r"start_m = 2000\.0.*overlaps"),
    ],
)
def test_bad_layouts_name_the_parameter(zmigrod_cfg, mutate, match):
    with pytest.raises(ValueError, match=match):
        TrackLayout.from_config(_mutated(zmigrod_cfg, mutate))


def test_distance_outside_the_track_is_rejected(zmigrod):
    with pytest.raises(ValueError, match=r"outside the track"):
        zmigrod.curvature([-1.0, 10.0])
    with pytest.raises(ValueError, match=r"number = 7"):
        zmigrod.section_bounds(7)


# ---------------------------------------------------------------- German spectrum


def test_spectrum_formula_and_closed_form_band_integral():
    spec = GermanSpectrum.high()
    omega = np.array([0.01, 0.1, 1.0])
    direct = 1.08e-6 * 0.8246**2 / ((omega**2 + 0.0206**2) * (omega**2 + 0.8246**2))
    assert np.allclose(spec.psd_vertical(omega), direct, rtol=1e-14)
    lo, hi = 2 * np.pi / 1000, 2 * np.pi / 5
    for direction in ("vertical", "lateral"):
        numeric = quad(spec.psd, lo, hi, args=(direction,), points=[0.02, 0.1], limit=200)[0]
        assert spec.band_variance(lo, hi, direction) == pytest.approx(numeric, rel=1e-9)
    # RMS of the reference note: about 8 / 6 mm (high) and 4.9 / 3.6 mm (low)
    for s, expect in ((spec, (8.0, 6.0)), (GermanSpectrum.low(), (4.9, 3.6))):
        rms = [1e3 * np.sqrt(s.band_variance(lo, hi, d)) for d in ("vertical", "lateral")]
        assert rms == pytest.approx(expect, abs=0.1)
    # cross-level and gauge vanish at zero wavenumber and share the Omega_s corner
    assert spec.psd_crosslevel(0.0) == 0 and spec.psd_gauge(0.0) == 0
    assert spec.psd_crosslevel(0.3) == pytest.approx(
        spec.psd_gauge(0.3) * spec.a_vertical / spec.a_gauge / 0.75**2, rel=1e-12
    )


@pytest.mark.parametrize("spacing", ["log_jitter", "log", "uniform"])
def test_harmonic_power_equals_band_integral(spacing):
    irr = TrackIrregularities(spacing=spacing, seed=11)
    for c in PROFILE_CHANNELS:
        direction = "vertical" if c.startswith("z") else "lateral"
        band = irr.spectrum.band_variance(irr.omega_lo, irr.omega_hi, direction)
        assert irr.variance(c) == pytest.approx(band, rel=1e-12)
        assert np.all((irr.omega[c] >= irr.omega_lo) & (irr.omega[c] <= irr.omega_hi))


def test_welch_psd_matches_the_spectrum_across_the_band(long_profile):
    """Tolerance: 8 % on the power in each of 10 bands of 20 harmonic bins (5-1000 m)."""
    irr, s, prof = long_profile
    ds = s[1] - s[0]
    for channel, direction in (("z_left", "vertical"), ("y_right", "lateral")):
        f, p_f = welch(prof[channel], fs=1.0 / ds, nperseg=32768)  # one-sided, per cycle/m
        omega, p_omega = 2 * np.pi * f, p_f / (2 * np.pi)  # per rad/m
        d_omega = omega[1] - omega[0]
        edges = irr.bin_edges
        for g in range(0, irr.n_harmonics, 20):
            lo, hi = edges[g], edges[g + 20]
            sel = (omega >= lo) & (omega < hi)
            measured = np.sum(p_omega[sel]) * d_omega
            analytic = irr.spectrum.band_variance(lo, hi, direction)
            assert measured == pytest.approx(analytic, rel=0.08), (channel, g)
        # and nothing outside the band
        out = (omega > 1.1 * irr.omega_hi)
        assert np.sum(p_omega[out]) * d_omega < 1e-4 * irr.variance(channel)


def test_profile_variance_equals_the_spectrum_integral(long_profile):
    irr, _, prof = long_profile
    for channel, direction in (("z_left", "vertical"), ("y_right", "lateral")):
        band = irr.spectrum.band_variance(irr.omega_lo, irr.omega_hi, direction)
        assert np.var(prof[channel]) == pytest.approx(band, rel=0.03)
        assert abs(np.mean(prof[channel])) < 0.05 * np.sqrt(band)


def test_rails_and_directions_are_independent(long_profile):
    _, _, prof = long_profile
    r = np.corrcoef(prof["z_left"], prof["y_right"])[0, 1]
    assert abs(r) < 0.1


def test_expected_window_std_matches_windowed_realisation(long_profile):
    irr, s, prof = long_profile
    window = 100.0
    n = int(window / (s[1] - s[0]))
    z = prof["z_left"][: (len(s) // n) * n].reshape(-1, n)
    measured = 1e3 * np.sqrt(np.mean(np.var(z, axis=1)))
    assert measured == pytest.approx(expected_window_std(irr, window)["Left Z"], rel=0.05)
    # a 100 m window sees clearly less than the full-band RMS (long waves are trends there)
    assert expected_window_std(irr, window)["Left Z"] < 0.8e3 * np.sqrt(irr.variance("z_left"))


def test_same_seed_is_bit_identical_and_different_seeds_differ():
    s = np.linspace(-50.0, 2000.0, 5001)
    a = load_irregularities("german_high", seed=7).evaluate(s)
    b = load_irregularities("german_high", seed=7).evaluate(s)
    c = load_irregularities("german_high", seed=8).evaluate(s)
    keys = {f"{ch}{x}" for ch in PROFILE_CHANNELS for x in ("", "_d1", "_d2")}
    assert a.keys() == b.keys() == keys
    for key in a:
        assert np.array_equal(a[key], b[key])
        assert not np.allclose(a[key], c[key])


def test_derivatives_match_finite_differences():
    irr = TrackIrregularities(seed=2)
    rng = np.random.default_rng(0)
    s = np.sort(rng.uniform(0, 7725, 300))
    h = 1e-3
    mid, plus, minus = irr.evaluate(s), irr.evaluate(s + h), irr.evaluate(s - h)
    for c in PROFILE_CHANNELS:
        d1 = (plus[c] - minus[c]) / (2 * h)
        d2 = (plus[c] - 2 * mid[c] + minus[c]) / h**2
        assert np.max(np.abs(d1 - mid[f"{c}_d1"])) < 1e-6 * np.std(mid[f"{c}_d1"])
        assert np.max(np.abs(d2 - mid[f"{c}_d2"])) < 1e-3 * np.std(mid[f"{c}_d2"])
        fd1 = (plus[f"{c}_d1"] - minus[f"{c}_d1"]) / (2 * h)
        assert np.max(np.abs(fd1 - mid[f"{c}_d2"])) < 1e-6 * np.std(mid[f"{c}_d2"])


def test_uniform_grid_fast_path_agrees_with_direct_evaluation():
    irr = TrackIrregularities(seed=4)
    s = np.arange(0.0, 3000.0, 0.25)  # uniform grid: tabulated phasors
    fast = irr.evaluate(s, chunk=1000)
    order = np.random.default_rng(1).permutation(s.size)  # shuffled: direct exp per point
    direct = irr.evaluate(s[order])
    for key in fast:
        scale = np.std(fast[key])
        assert np.max(np.abs(fast[key][order] - direct[key])) < 1e-10 * scale


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_log_jitter_never_repeats_but_uniform_spacing_does(seed):
    """Autocorrelation envelope |sum a_k^2 exp(i Omega_k L)| / sum a_k^2 of a realisation."""
    lags = np.linspace(500.0, 8000.0, 15001)

    def envelope(irr, c):
        w = irr.amplitude[c] ** 2
        return np.abs(np.exp(1j * np.outer(lags, irr.omega[c])) @ w) / w.sum()

    jittered = TrackIrregularities(spacing="log_jitter", seed=seed)
    uniform = TrackIrregularities(spacing="uniform", seed=seed)
    d_omega = (2 * np.pi / 5 - 2 * np.pi / 1000) / 200
    assert uniform.repeat_length_m == pytest.approx(2 * np.pi / d_omega)
    assert 1000 < uniform.repeat_length_m < 1010 and jittered.repeat_length_m == np.inf
    for c in PROFILE_CHANNELS:
        assert envelope(jittered, c).max() < 0.4
        near = np.abs(lags - uniform.repeat_length_m) < 1.0
        assert envelope(uniform, c)[near].max() > 0.999
    # jittered frequencies differ between seeds, so realisations share no line spectrum
    other = TrackIrregularities(spacing="log_jitter", seed=seed + 100)
    assert not np.allclose(jittered.omega["z_left"], other.omega["z_left"])


# ---------------------------------------------------------------- shorter waves (issue 9)


@pytest.mark.parametrize(("wavelength_min_m", "n"), [(5.0, 200), (1.0, 261), (0.5, 287)])
def test_harmonics_are_set_per_decade_so_a_wider_band_keeps_the_spacing(wavelength_min_m, n):
    irr = load_irregularities("german_high")
    wider = TrackIrregularities(irr.spectrum, wavelength_min_m=wavelength_min_m)
    assert wider.n_harmonics == n
    # log-spaced bins: the same ratio of neighbouring edges within 0.2 % for every band
    ratio = wider.bin_edges[1:] / wider.bin_edges[:-1]
    assert np.allclose(ratio, irr.bin_edges[1] / irr.bin_edges[0], rtol=2e-3)
    assert wider.bin_edges[-1] == pytest.approx(2 * np.pi / wavelength_min_m)


def test_welch_psd_matches_the_spectrum_down_to_half_a_metre():
    """The new short waves (0.5-20 m), as the 5-1000 m check above: 40 km at 0.125 m
    (Nyquist wavelength 0.25 m), power in groups of 20 harmonic bins within 8 %."""
    irr = TrackIrregularities(wavelength_min_m=0.5, seed=3)
    ds = 0.125
    prof = irr.evaluate(np.arange(0.0, 40e3, ds), channels=("z_left", "y_right"))
    for channel, direction in (("z_left", "vertical"), ("y_right", "lateral")):
        f, p_f = welch(prof[channel], fs=1.0 / ds, nperseg=32768)
        omega, p_omega = 2 * np.pi * f, p_f / (2 * np.pi)
        d_omega = omega[1] - omega[0]
        starts = [g for g in range(0, irr.n_harmonics, 20) if irr.bin_edges[g] > 2 * np.pi / 20]
        for g in starts:
            lo, hi = irr.bin_edges[g], irr.bin_edges[min(g + 20, irr.n_harmonics)]
            sel = (omega >= lo) & (omega < hi)
            measured = np.sum(p_omega[sel]) * d_omega
            assert measured == pytest.approx(irr.spectrum.band_variance(lo, hi, direction),
                                             rel=0.08), (channel, g)
        assert np.sum(p_omega[omega > 1.1 * irr.omega_hi]) * d_omega < 1e-4 * irr.variance(channel)


def test_curvature_variance_is_the_closed_form_band_integral():
    """sum a_k^2 Omega_k^4 / 2 of the synthesis against integral Omega^4 S dOmega (rail
    acceleration / V^2), and the slope likewise; jittered frequencies scatter by ~1 %."""
    for wavelength_min in (5.0, 1.0, 0.5):
        irr = TrackIrregularities(wavelength_min_m=wavelength_min, seed=1)
        for d in (1, 2):
            synthesised = np.sum(irr.amplitude["z_left"] ** 2 * irr.omega["z_left"] ** (2 * d)) / 2
            closed = irr.spectrum.band_variance(irr.omega_lo, irr.omega_hi, "vertical", d)
            assert synthesised == pytest.approx(closed, rel=0.03), (wavelength_min, d)


def test_band_statistics_add_up_and_show_where_the_rail_acceleration_is():
    spec = GermanSpectrum.high()
    table = wavelength_band_statistics(spec, (1000.0, 200.0, 50.0, 20.0, 10.0, 5.0, 2.0, 1.0))
    bands, total = table.iloc[:-1], table.loc["all"]
    for column in ("vertical_rms_mm", "alignment_rms_mm", "vertical_rail_acc_rms_ms2"):
        assert np.sqrt(np.sum(bands[column] ** 2)) == pytest.approx(total[column], rel=1e-9)
    assert total["harmonics"] == pytest.approx(261, abs=0.5)
    assert table.loc["10-5 m", "f_hi_hz"] == pytest.approx(160 / 3.6 / 5)  # 8.9 Hz
    # 5-1000 m: the reference note's 8 mm; 1-5 m adds little height ...
    study = wavelength_band_statistics(spec, (1000.0, 5.0)).loc["all"]
    assert study["vertical_rms_mm"] == pytest.approx(8.05, abs=0.01)
    assert total["vertical_rms_mm"] < 1.01 * study["vertical_rms_mm"]
    # ... but most of the rail acceleration: the curvature spectrum is white above Omega_c
    assert total["vertical_rail_acc_rms_ms2"] > 3 * study["vertical_rail_acc_rms_ms2"]
    with pytest.raises(ValueError, match=r"band_edges_m = \[5.0, 10.0\]"):
        wavelength_band_statistics(spec, (5.0, 10.0))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"wavelength_min_m": 1000.0, "wavelength_max_m": 5.0},
         r"wavelength_max_m = 5\.0.*inverted"),
        ({"wavelength_min_m": -5.0}, r"wavelength_min_m = -5\.0"),
        ({"harmonics_per_decade": 0}, r"harmonics_per_decade = 0 must be > 0"),
        ({"harmonics_per_decade": float("inf")}, r"harmonics_per_decade = inf"),
        ({"harmonics_per_decade": 0.1}, r"harmonics_per_decade = 0\.1 gives no harmonic"),
        ({"spacing": "random"}, r"spacing = 'random'"),
    ],
)
def test_bad_synthesis_parameters_name_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TrackIrregularities(**kwargs)


def test_bad_spectrum_parameters_name_the_parameter():
    with pytest.raises(ValueError, match=r"a_vertical = -1e-06"):
        GermanSpectrum(a_vertical=-1e-6)
    with pytest.raises(ValueError, match=r"omega_r = 0\.0"):
        GermanSpectrum(omega_r=0.0)
    cfg = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "irregularity" / "german_high.yaml"))
    cfg["spectrum"]["a_alignment_m_rad"] = -2.0
    # from a config, the key is named with its path (damperml.schema)
    with pytest.raises(ValueError, match=r"irregularity\.spectrum\.a_alignment_m_rad = -2\.0: "
                                         r"must be >= 0 \[m rad\]"):
        TrackIrregularities.from_config(cfg)
    # the old fixed harmonic count is refused with the key that replaced it
    cfg = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "irregularity" / "german_high.yaml"))
    cfg["n_harmonics"] = 200
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['n_harmonics'\].*harmonics_per_decade"):
        TrackIrregularities.from_config(cfg)


# ---------------------------------------------------------------- statistics vs Tab. 3/4


def test_statistics_table_layout_and_values():
    irr = load_irregularities("german_high")
    s = np.linspace(0, 7725, 7726)
    table = irregularity_statistics(irr, s)
    assert list(table.columns) == ["Left Y", "Left Z", "Right Y", "Right Z"]
    assert list(table.index) == ["Min.", "Max.", "Standard dev."]
    prof = irr.evaluate(s)
    assert table.loc["Max.", "Right Z"] == pytest.approx(1e3 * prof["z_right"].max())
    assert table.loc["Standard dev.", "Left Y"] == pytest.approx(1e3 * prof["y_left"].std())
    assert np.all(table.loc["Min."] < 0) and np.all(table.loc["Max."] > 0)


def test_comparison_with_paper_puts_tab3_and_tab4_next_to_ours():
    irr = load_irregularities("german_high")
    table = compare_with_paper(irr, step_m=1.0)
    assert set(table.index.get_level_values("track")) == {"s_curve", "zmigrod"}
    for track, paper in (("s_curve", PAPER_TAB3), ("zmigrod", PAPER_TAB4)):
        block = table.loc[track]
        for col in paper.columns:
            assert np.allclose(block[(col, "paper")].to_numpy(), paper[col].to_numpy())
    assert table.loc[("zmigrod", "Standard dev."), ("Left Z", "paper")] == 4.44


def test_common_lateral_rails_share_the_alignment_only():
    s = np.linspace(0, 3000, 3001)
    common = TrackIrregularities(seed=9, lateral_rails="common").evaluate(s)
    independent = TrackIrregularities(seed=9).evaluate(s)
    assert np.array_equal(common["y_right"], common["y_left"])
    assert np.array_equal(common["y_right_d2"], common["y_left_d2"])
    for key in ("z_left", "z_right", "y_left", "z_right_d1"):
        assert np.array_equal(common[key], independent[key])
    assert not np.allclose(independent["y_right"], independent["y_left"])
    with pytest.raises(ValueError, match=r"lateral_rails = 'mirrored'"):
        TrackIrregularities(lateral_rails="mirrored")
