"""Tests of damperml.analysis: formulas 14-15, percentage changes, S-curve, PSDs, eigenvalues."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest
from conftest import compose_config
from scipy import signal

from damperml import analysis as an
from damperml.channels import CHANNELS
from damperml.io import to_plain
from damperml.ml.features import FeatureConfig
from damperml.scenarios import DAMPERS
from damperml.sim.irregularity import load_irregularities
from damperml.sim.track import load_track
from damperml.sim.vehicle import N_DOF, load_vehicle

# -- formulas -------------------------------------------------------------------------------


def test_nadal_limit_closed_forms():
    b, mu = math.radians(70.0), 0.3
    expected = (math.tan(b) - mu) / (1.0 + mu * math.tan(b))
    assert an.nadal_limit(70.0, 0.3) == pytest.approx(expected, rel=1e-14)
    # the same equilibrium written as the friction angle subtracted from the flange angle
    assert an.nadal_limit(70.0, 0.3) == pytest.approx(math.tan(b - math.atan(mu)), rel=1e-12)
    assert an.nadal_limit(70.0, 0.3) == pytest.approx(1.3416, abs=1e-4)
    # frictionless flange: Y/Q = tan(beta); more friction lowers the limit
    assert an.nadal_limit(60.0, 0.0) == pytest.approx(math.sqrt(3.0), rel=1e-12)
    lims = [an.nadal_limit(70.0, m) for m in (0.1, 0.2, 0.3, 0.4)]
    assert all(a > b for a, b in itertools.pairwise(lims))


@pytest.mark.parametrize("angle, mu", [(0.0, 0.3), (90.0, 0.3), (70.0, -0.1), (70.0, math.nan)])
def test_nadal_limit_rejects_bad_input(angle, mu):
    with pytest.raises(ValueError, match="flange_angle_deg|mu"):
        an.nadal_limit(angle, mu)


def test_t_gamma_hand_case_and_linear_creep():
    # creep forces oppose the creepages: Fx gx = -2 N, Fy gy = -2 N -> T-gamma = 4 N
    assert an.t_gamma(-1000.0, -2000.0, 2e-3, 1e-3) == pytest.approx(4.0)
    # linear creep F = -f xi: T-gamma = f11 gx^2 + f22 gy^2 (the dissipated power / V)
    f11, f22 = 9.0e6, 8.0e6
    gx, gy = np.array([1e-3, -2e-3]), np.array([5e-4, 3e-4])
    np.testing.assert_allclose(an.t_gamma(-f11 * gx, -f22 * gy, gx, gy),
                               f11 * gx**2 + f22 * gy**2, rtol=1e-14)


def test_percentage_change():
    assert an.percentage_change(100.0, 110.0) == pytest.approx(10.0)
    assert an.percentage_change(-50.0, -49.0) == pytest.approx(2.0)   # larger value: positive
    assert an.percentage_change(-50.0, -51.0) == pytest.approx(-2.0)
    out = an.percentage_change([0.0, 4.0], [1.0, 3.0])
    assert math.isnan(out[0]) and out[1] == pytest.approx(-25.0)


def test_flange_climb_ratio_signs():
    # the right rail pushing the right wheel to the left (+y) and the left rail pushing the
    # left wheel to the right (-y) are both flange-climb loads
    assert an.flange_climb_ratio(30e3, 60e3, "1R") == pytest.approx(0.5)
    assert an.flange_climb_ratio(-30e3, 60e3, "1L") == pytest.approx(0.5)
    # a lifted wheel (Q <= 0) has no meaningful Y/Q
    assert np.isnan(an.flange_climb_ratio([1e3], [0.0], "1L")).all()
    with pytest.raises(ValueError, match="wheel"):
        an.flange_climb_ratio(1.0, 1.0, "5L")


def test_lead_in_shifts_the_geometry():
    lay = load_track("s_curve")
    ext = an.with_lead_in(lay, 20.0)
    s = np.linspace(0.0, lay.length_m, 1001)
    assert ext.length_m == pytest.approx(lay.length_m + 20.0)
    np.testing.assert_allclose(ext.curvature(s + 20.0), lay.curvature(s), atol=1e-15)
    np.testing.assert_allclose(ext.cant(s + 20.0), lay.cant(s), atol=1e-15)
    np.testing.assert_allclose(ext.curvature(np.linspace(0, 20.0, 50)), 0.0)


def test_safety_statistics_on_hand_signals():
    nom = pd.DataFrame({"1L_Y_N": [1.0, 3.0], "1L_Y/Q": [0.1, 0.3], "1L_T_gamma_N": [2.0, 2.0]})
    fau = pd.DataFrame({"1L_Y_N": [1.0, 5.0], "1L_Y/Q": [0.1, 0.3], "1L_T_gamma_N": [1.0, 3.0]})
    t = an.safety_statistics({"nominal": nom, "faulty": fau}, wheels=["1L"])
    assert t.loc[("Y_N", "1L", "max"), "change_pct"] == pytest.approx(100 * (5 - 3) / 3)
    assert t.loc[("Y_N", "1L", "mean"), "change_pct"] == pytest.approx(50.0)
    assert t.loc[("Y/Q", "1L", "std"), "change_pct"] == pytest.approx(0.0)
    assert t.loc[("T_gamma_N", "1L", "std"), "nominal"] == 0.0
    assert math.isnan(t.loc[("T_gamma_N", "1L", "std"), "change_pct"])
    fau.loc[1, "1L_Y/Q"] = np.nan   # a lifted-wheel sample is left out
    t = an.safety_statistics({"nominal": nom, "faulty": fau}, wheels=["1L"])
    assert t.loc[("Y/Q", "1L", "max"), "faulty"] == pytest.approx(0.1)


# -- the S-curve with the coach simulator ------------------------------------------------------


@pytest.fixture(scope="module")
def coach():
    return load_vehicle()


@pytest.fixture(scope="module")
def s_curve(coach):
    lay = load_track("s_curve")
    irr = load_irregularities("german_high", seed=3)
    table, signals = an.s_curve_safety(coach, lay, irr, 50.0, an.PAPER_FAULT,
                                       return_signals=True)
    return lay, irr, table, signals


def test_s_curve_fault_changes_the_statistics(s_curve):
    _, _, table, signals = s_curve
    assert set(table.index.get_level_values("quantity")) == set(an.SAFETY_QUANTITIES)
    assert np.isfinite(table[["nominal", "faulty"]].to_numpy()).all()
    for cond in an.CONDITIONS:
        for q in an.SAFETY_QUANTITIES:
            for w in an.SAFETY_WHEELS:
                lo, mean, hi = (table.loc[(q, w, s), cond] for s in ("min", "mean", "max"))
                assert lo <= mean <= hi
    # 90 % less damping on wheelset 1 must show in its wheel forces
    assert table.change_pct.abs().max() > 1e-3
    assert not np.allclose(signals["nominal"]["1L_Q_N"], signals["faulty"]["1L_Q_N"])
    # the statistics cover the leading wheelset's passage over the whole S-curve
    s = signals["nominal"]["s_ws1_m"]
    assert s.min() <= 0.1 and s.max() >= 99.9


def test_s_curve_outer_wheel_flanges(s_curve):
    lay, _, table, signals = s_curve
    sig = signals["nominal"]
    # the leading wheelset runs against the outer rail: the right wheel in the left curve,
    # the left wheel in the right curve (conf/track/s_curve.yaml: left 17-37 m, right 63-83 m)
    s_max_r = sig.loc[sig["1R_climb_Y/Q"].idxmax(), "s_ws1_m"]
    s_max_l = sig.loc[sig["1L_climb_Y/Q"].idxmax(), "s_ws1_m"]
    assert lay.curvature(s_max_r) > 0 and lay.curvature(s_max_l) < 0
    assert table.attrs["nadal_limit"] == pytest.approx(an.nadal_limit(70.0, 0.3))


def test_s_curve_t_gamma_is_dissipation(coach, s_curve):
    lay, irr, _, _ = s_curve
    runs = an.simulate_pair(coach, lay, irr, 50.0, {"1L": 1.0}, s_end_m=40.0)
    ex = runs["nominal"].extra
    # creep forces oppose creepages on every wheel and sample: both products are <= 0
    assert (ex["creep_force_x_N"] * ex["creepage_x"]).max() <= 1e-9
    assert (ex["creep_force_y_N"] * ex["creepage_y"]).max() <= 1e-9
    # formula 15 here agrees with the simulator's own wear-number output
    sig = an.wheel_signals(runs["nominal"], coach, ["1L", "1R"])
    np.testing.assert_allclose(sig["1R_T_gamma_N"], ex["wear_number_N"][:, 1], rtol=1e-12)
    # a "fault" that keeps every damper nominal gives the identical run
    np.testing.assert_array_equal(runs["nominal"].acc, runs["faulty"].acc)


def test_s_curve_bad_input(coach):
    lay = load_track("s_curve")
    with pytest.raises(ValueError, match="lead_in_m"):
        an.s_curve_safety(coach, lay, None, lead_in_m=5.0)
    with pytest.raises(ValueError, match="one wheelset"):
        an.s_curve_safety(coach, lay, None, wheels=("1L", "2R"))
    with pytest.raises(ValueError, match="damper"):
        an.s_curve_safety(coach, lay, None, fault={"9X": 0.1})


# -- PSDs --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def psd(coach):
    lay = load_track("zmigrod")
    irr = load_irregularities("german_high", seed=1)
    return an.psd_comparison(coach, lay, irr, 100.0, sections=(1, 6), max_length_m=250.0), lay, irr


def test_psd_rigid_track_axlebox_ignores_the_damper(psd):
    df, _, _ = psd
    summary = an.psd_change_summary(df)
    for sec in (1, 6):
        ax = df[(df.channel == "axlebox_1L_z") & (df.section == sec)]
        # on the rigid track the axlebox moves with the rail whatever the damper
        np.testing.assert_allclose(ax[ax.condition == "faulty"].psd.to_numpy(),
                                   ax[ax.condition == "nominal"].psd.to_numpy(), rtol=1e-12)
        assert abs(summary.loc[(100.0, sec, "frame_1L_z"), "change_pct"]) > 1e-3
    assert set(df.channel) == set(an.PSD_CHANNELS)
    assert df.freq_hz.max() < FeatureConfig().n_bins * FeatureConfig().bin_width_hz


def test_psd_equals_scipy_welch(coach, psd):
    df, lay, irr = psd
    a, _ = lay.section_bounds(6)
    run = an.simulate_pair(coach, lay, irr, 100.0, s_start_m=a, s_end_m=a + 250.0)["faulty"]
    fs, w = 200.0, FeatureConfig().welch
    x = run.acc[:, CHANNELS.index("frame_1L_z")]
    nper = min(int(w.segment_s * fs), x.size)
    f, p = signal.welch(x, fs, window=w.window, nperseg=nper, noverlap=int(w.overlap * nper),
                        nfft=10000, detrend=w.detrend, scaling="density")
    g = df[(df.channel == "frame_1L_z") & (df.section == 6) & (df.condition == "faulty")]
    np.testing.assert_allclose(g.freq_hz.to_numpy(), f[: len(g)], rtol=1e-12)
    np.testing.assert_allclose(g.psd.to_numpy(), p[: len(g)], rtol=1e-8, atol=1e-14)


def test_psd_change_summary_band_rms():
    f = np.arange(0.0, 10.0, 0.1)
    df = pd.concat([pd.DataFrame({"speed_kmh": 100.0, "section": 1, "channel": "c",
                                  "condition": c, "freq_hz": f, "psd": level})
                    for c, level in (("nominal", 0.04), ("faulty", 0.09))])
    s = an.psd_change_summary(df, band_hz=(2.0, 6.0)).loc[(100.0, 1, "c")]
    # flat PSD S over 4 Hz: RMS = sqrt(4 S)
    assert s.nominal_ms2 == pytest.approx(math.sqrt(4 * 0.04), rel=1e-9)
    assert s.faulty_ms2 == pytest.approx(math.sqrt(4 * 0.09), rel=1e-9)
    assert s.change_pct == pytest.approx(50.0)


# -- eigenvalues -------------------------------------------------------------------------------


def test_modes_comparison_trace_and_bogie_modes(coach):
    cmp = an.modes_comparison(coach, 100.0, an.PAPER_FAULT, oscillatory_only=False)
    assert cmp.attrs["counts"]["nominal"] == cmp.attrs["counts"]["faulty"] == len(cmp)

    def eig_sum(lam):  # complex pairs are listed once: count the conjugate too
        lam = np.asarray(lam, dtype=complex)
        return float(np.sum(np.where(np.abs(lam.imag) > 1e-9, 2.0, 1.0) * lam.real))

    # sum of eigenvalues = trace(A) = -trace(M^-1 C); removing 0.9 c_nom from dampers 1L and
    # 1R raises it by 0.9 c_nom sum_e j_e^T M^-1 j_e over their Jacobian rows
    c_nom = float(coach.params["primary"]["c_vertical_Ns_m"])  # YAML may give "4.0e3"
    minv = np.linalg.inv(coach.M)
    dtrace = sum(0.9 * c_nom * coach.element_rows[f"primary_damper_{w}"][:N_DOF] @ minv
                 @ coach.element_rows[f"primary_damper_{w}"][:N_DOF] for w in ("1L", "1R"))
    assert dtrace > 0
    assert eig_sum(cmp.eigenvalue_faulty) - eig_sum(cmp.eigenvalue) == pytest.approx(dtrace, rel=1e-6)
    # less damping between wheelset and bogie: the largest loss of damping ratio is in a
    # bogie mode, and no mode gains noticeable damping
    osc = an.modes_comparison(coach, 100.0, an.PAPER_FAULT)
    worst = osc.loc[osc.d_damping_ratio.idxmin()]
    assert worst["name"].startswith("bogie") and worst.d_damping_ratio < -0.01
    assert osc.d_damping_ratio.max() < 1e-3
    same = an.modes_comparison(coach, 100.0, {d: 1.0 for d in DAMPERS})
    np.testing.assert_allclose(same.d_damping_ratio, 0.0, atol=1e-12)


def test_plots_return_figures(s_curve, psd, coach):
    _, _, table, signals = s_curve
    run = an.simulate_pair(coach, load_track("s_curve"), None, 50.0, s_end_m=20.0)["faulty"]
    figs = [an.plot_s_curve_changes(table),
            an.plot_s_curve_signals(signals, table.attrs["nadal_limit"]),
            an.plot_psd_comparison(psd[0]),
            an.plot_run_channels(run, ["frame_1L_z", "carbody_1_y"])]
    assert [len(f.axes) for f in figs] == [3, 6, 6, 2]
    with pytest.raises(ValueError, match="change_pct"):
        an.plot_s_curve_changes(table.drop(columns="change_pct"))
    with pytest.raises(ValueError, match="channels"):
        an.plot_run_channels(run, ["frame_9L_z"])


def test_save_study_figures_writes_everything(tmp_path, coach):
    cfg = compose_config("+analysis=study", "analysis.psd.speeds_kmh=[100.0]",
                         "analysis.psd.sections=[6]", "analysis.psd.max_length_m=150.0")
    out = an.save_study_figures(tmp_path, cfg, coach)
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == sorted(k for k in out if "." in k)   # no temporary files left behind
    assert all((tmp_path / f).stat().st_size > 0 for f in files)
    back = pd.read_csv(tmp_path / "s_curve_safety.csv", index_col=[0, 1, 2])
    np.testing.assert_allclose(back.change_pct.to_numpy(), out["s_curve"].change_pct.to_numpy())
    # the settings are the analysis group's: one speed, one section, the study's fault
    summary = out["psd_summary"]
    assert set(summary.index.get_level_values("speed_kmh")) == {100.0}
    assert set(summary.index.get_level_values("section")) == {6}
    assert out["modes"].attrs["speed_kmh"] == cfg.analysis.modes.speed_kmh


def test_study_settings_name_a_missing_group_and_bad_keys():
    with pytest.raises(ValueError, match=r"\+analysis=study"):
        an.study_settings(compose_config())
    plain = to_plain(compose_config("+analysis=study"))
    assert an.study_settings(plain)["fault"] == an.PAPER_FAULT  # conf holds the paper's fault
    plain["analysis"]["psd"]["speed"] = plain["analysis"]["psd"].pop("speeds_kmh")
    with pytest.raises(ValueError, match=r"analysis\.psd: unknown key\(s\) \['speed'\]; known: "):
        an.study_settings(plain)
    del plain["analysis"]["psd"]["speed"]
    with pytest.raises(ValueError, match=r"analysis\.psd: missing key\(s\) \['speeds_kmh'\]"):
        an.study_settings(plain)
    plain["analysis"]["psd"]["speeds_kmh"] = [100.0, -160.0]
    with pytest.raises(ValueError, match=r"analysis\.psd\.speeds_kmh = \[100\.0, -160\.0\]: must "
                                         r"be a list of one or more values each > 0 \[km/h\]"):
        an.study_settings(plain)
