"""Tests of the coach's model-based damper fault detector (damperml.diagnosis.kalman_bank,
issue 6 s. 3 and issue 14).

Facts pinned: the rail shaping filter reproduces the German spectrum and its low-pass (2nd and
6th order); the Van Loan discretisation equals quadrature; the doubling Riccati solution equals
scipy's QZ one; a Kalman filter on data of its own model gives white innovations with the
predicted covariance (an independent statistical check of the Riccati solution); the modal
innovations equal the state-space loop; the likelihood ranks damper hypotheses by their
distance from the truth; the sensor-noise estimate recovers a known added noise level; on the
nonlinear simulator a heavily degraded damper (1L at 10 %) is found and the nominal vehicle is
not flagged, also with sensor noise and a payload the bank must estimate; the nuisance search
finds a parabola's vertex; the paired window aggregate is blind to what all hypotheses share;
the bank is built from conf/coach_observer by hydra.utils.instantiate; the detect app scores
and logs like a classifier.
"""

from __future__ import annotations

import copy
import os

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from conftest import compose_config
from hydra.utils import instantiate
from mlflow.tracking import MlflowClient

from damperml.apps import detect
from damperml.channels import CHANNELS
from damperml.diagnosis import coach_filter_model, kalman_bank
from damperml.io import load_config_group, to_plain
from damperml.lti import StateSpace
from damperml.runs import write_run
from damperml.scenarios import Scenario, scenarios_from_config
from damperml.sim.irregularity import GermanSpectrum, load_irregularities
from damperml.sim.simulation import simulate_batch
from damperml.sim.track import load_track
from damperml.sim.vehicle import load_vehicle


@pytest.fixture(scope="module")
def coach():
    return load_vehicle()


@pytest.fixture(scope="module")
def model_options():
    """The detector's coach_filter_model settings, as conf/coach_observer gives them, for the
    study's excitation band (the bank takes the band from each run)."""
    options = instantiate(compose_config().coach_observer.bank.model_options, _convert_="all")
    return {**options, "wavelength_min_m": 5.0}


def make_bank(*overrides: str, coach) -> kalman_bank.KalmanFilterBank:
    """The bank of the composed config (``overrides``) on ``coach``, built as the app builds it."""
    cfg = compose_config(*overrides)
    return instantiate(cfg.coach_observer.bank, coach, scenarios_from_config(to_plain(cfg.scenarios)))


# ---------------------------------------------------------------- shaping filter


@pytest.mark.parametrize("order", [2, 6])
def test_shaping_filter_reproduces_german_spectrum_and_lowpass(order):
    spec = GermanSpectrum.high()
    v = 160 / 3.6
    f = coach_filter_model.rail_shaping_filter(spec, v, wavelength_min_m=5.0, lowpass_order=order)
    assert f.n_states == 2 + order
    # far below the cut: one-sided time PSD = S(Omega) / V with Omega = omega / V
    omega = v * np.array([0.005, 0.03, 0.2, 0.6, 1.5, 3.0])
    got = coach_filter_model.rail_input_psd(f, omega)
    want = spec.psd_vertical(omega / v) / v
    wb = 2 * np.pi * v / 5.0
    butter = 1.0 / (1.0 + (omega / wb) ** (2 * order))
    np.testing.assert_allclose(got, want * butter, rtol=1e-9)
    # at the cut a Butterworth passes half the power, whatever its order
    at_cut = coach_filter_model.rail_input_psd(f, [wb])[0] / (spec.psd_vertical(wb / v) / v)
    assert at_cut == pytest.approx(0.5, rel=1e-9)
    # velocity and acceleration outputs are the derivatives: |j omega|^2 and omega^4 factors
    np.testing.assert_allclose(coach_filter_model.rail_input_psd(f, omega, output=1), got * omega**2, rtol=1e-9)
    np.testing.assert_allclose(coach_filter_model.rail_input_psd(f, omega, output=2), got * omega**4, rtol=1e-9)


def test_shaping_filter_without_lowpass_has_the_spectrum_variance():
    spec = GermanSpectrum.high()
    v = 100 / 3.6
    f = coach_filter_model.rail_shaping_filter(spec, v, wavelength_min_m=np.inf, lowpass_order=0)
    # stationary variance from the Lyapunov equation = integral of the spectrum over all
    # wavenumbers (closed form of GermanSpectrum.band_variance)
    p = scipy.linalg.solve_continuous_lyapunov(f.A, -f.B @ f.B.T)
    var = float(f.C[0] @ p @ f.C[0])
    assert var == pytest.approx(float(spec.band_variance(0.0, np.inf)), rel=1e-9)


def test_shaping_filter_rejects_bad_arguments():
    with pytest.raises(ValueError, match="speed_m_s"):
        coach_filter_model.rail_shaping_filter(GermanSpectrum.high(), 0.0, 5.0, 2)
    with pytest.raises(ValueError, match="wavelength_min_m"):
        coach_filter_model.rail_shaping_filter(GermanSpectrum.high(), 10.0, 0.0, 2)
    with pytest.raises(ValueError, match="lowpass_order"):
        coach_filter_model.rail_shaping_filter(GermanSpectrum.high(), 10.0, 5.0, 0)


# ---------------------------------------------------------------- Kalman filter


def test_van_loan_discretisation_matches_quadrature():
    a = np.array([[0.0, 1.0], [-40.0, -1.5]])
    bqb = np.array([[0.0, 0.0], [0.0, 3.0]])
    dt = 0.05
    # a damped oscillator driven by white noise of intensity 3 on its acceleration
    kf = kalman_bank.KalmanFilter(StateSpace(a, [[0.0], [1.0]], [[1.0, 0.0]]), [[3.0]], [[1e-4]], dt)
    phi, qd = kf.Phi, kf.Qd
    np.testing.assert_allclose(phi, scipy.linalg.expm(a * dt), rtol=1e-12)

    def integrand(s):
        e = scipy.linalg.expm(a * s)
        return (e @ bqb @ e.T).ravel()

    want = scipy.integrate.quad_vec(integrand, 0.0, dt, epsabs=1e-14)[0].reshape(2, 2)
    np.testing.assert_allclose(qd, want, rtol=1e-8, atol=1e-14)


def vertical_model(coach, options, fraction_1L: float) -> coach_filter_model.CoachFilterModel:
    """The vertical-plane model with 1L at ``fraction_1L`` and twice the study's model error."""
    return coach_filter_model.coach_filter_model(
        coach, 100.0, {"1L": fraction_1L}, **{
            **options, "dofs": coach_filter_model.VERTICAL_DOFS,
            "channels": coach_filter_model.VERTICAL_CHANNELS, "model_error_acc": 0.002,
            "model_error_rot": 0.002, "sensor_noise_ms2": 0.005})


@pytest.fixture(scope="module")
def vertical_filter(coach, model_options):
    model = vertical_model(coach, model_options, 0.1)
    return kalman_bank.KalmanFilter(model.system, model.Q, model.R, 1.0 / 200.0)


def test_innovations_are_white_with_the_predicted_covariance(vertical_filter):
    kf = vertical_filter
    # the slowest filter pole (the rails' height, seen only through its acceleration) has a
    # time constant of ~1900 samples: drop the start transient from x_hat = 0
    tau = -1.0 / np.log(np.abs(np.linalg.eigvals(kf.Af)).max())
    skip = int(1.6 * tau)
    y = kalman_bank.simulate_linear(kf, skip + 11000, rng=1)
    e = kf.normalised_innovations(kf.innovations(y))[skip:]
    m, p = e.shape
    # covariance of the whitened innovations = I: each entry within 5 sigma of its
    # sampling distribution (diag: sqrt(2/m), off-diagonal: sqrt(1/m))
    cov = e.T @ e / m
    assert np.all(np.abs(np.diag(cov) - 1.0) < 5 * np.sqrt(2.0 / m))
    off = cov[~np.eye(p, dtype=bool)]
    assert np.all(np.abs(off) < 5 * np.sqrt(1.0 / m))
    # whiteness: lag-1..5 cross-correlations vanish (Ljung-Box-like bound per entry)
    for lag in range(1, 6):
        c = e[lag:].T @ e[:-lag] / (m - lag)
        assert np.abs(c).max() < 5 * np.sqrt(1.0 / m), lag
    # mean normalised innovation squared per channel = 1
    nis = np.mean(np.sum(e * e, axis=1)) / p
    assert nis == pytest.approx(1.0, abs=5 * np.sqrt(2.0 / (m * p)))


def test_riccati_solution_is_a_fixed_point_of_the_kalman_recursion(vertical_filter):
    kf = vertical_filter
    p, h = kf.P, kf.H
    upd = p - p @ h.T @ np.linalg.solve(kf.S, h @ p)
    again = kf.Phi @ upd @ kf.Phi.T + kf.Qd
    np.testing.assert_allclose(again, p, rtol=1e-6, atol=1e-9 * np.abs(p).max())
    assert np.max(np.abs(np.linalg.eigvals(kf.Af))) < 1.0  # the filter is stable


def test_doubling_riccati_solution_equals_scipy_qz(vertical_filter):
    kf = vertical_filter

    def residual(p):  # of P = Phi P Phi' - Phi P H' (H P H' + R)^-1 H P Phi' + Qd
        s = kf.H @ p @ kf.H.T + kf.R
        g = kf.Phi @ p @ kf.H.T
        return np.abs(kf.Phi @ p @ kf.Phi.T - g @ np.linalg.solve(s, g.T) + kf.Qd - p).max()

    qz = scipy.linalg.solve_discrete_are(kf.Phi.T, kf.H.T, kf.Qd, kf.R)
    scale = np.abs(qz).max()
    # the same solution up to the problem's conditioning, and a fixed point to 1e-10 of P
    np.testing.assert_allclose(kf.P, qz, rtol=0, atol=1e-5 * scale)
    assert residual(kf.P) < 1e-10 * scale


def test_modal_innovations_equal_the_state_space_loop(vertical_filter):
    kf = vertical_filter
    y = kalman_bank.simulate_linear(kf, 3000, rng=4)
    modal = kf.innovations(y)
    loop = kf.innovations(y, method="loop")
    assert kf._modal is not None  # the modal form was used, not the fallback
    np.testing.assert_allclose(modal, loop, rtol=0, atol=1e-9 * np.abs(loop).max())
    # the fused scoring path gives the same log-likelihood terms on the scored rows
    scored = np.zeros(len(y), dtype=bool)
    scored[1000:2500] = True
    terms, nis = kf.record_terms(y, scored)
    np.testing.assert_allclose(terms, kf.log_likelihood_terms(loop[scored]), rtol=1e-9)
    e = kf.normalised_innovations(loop[scored])
    np.testing.assert_allclose(nis, np.sum(e * e, axis=1), rtol=1e-8)


def test_likelihood_ranks_hypotheses_by_distance_from_the_truth(coach, model_options,
                                                                vertical_filter):
    y = kalman_bank.simulate_linear(vertical_filter, 4000, rng=2)
    ll = {}
    for frac in (0.1, 0.3, 0.6, 1.0):
        model = vertical_model(coach, model_options, frac)
        kf = kalman_bank.KalmanFilter(model.system, model.Q, model.R, 1.0 / 200.0)
        ll[frac] = kf.log_likelihood_terms(kf.innovations(y)[200:]).sum()
    assert ll[0.1] > ll[0.3] > ll[0.6] > ll[1.0]


def test_model_rejects_bad_arguments(coach, model_options):
    def build(speed_kmh=100.0, **changes):
        return coach_filter_model.coach_filter_model(coach, speed_kmh, **{**model_options, **changes})

    with pytest.raises(ValueError, match="wheelset DOF"):
        build(dofs=["ws1_y"])
    with pytest.raises(ValueError, match="unknown channel"):
        build(channels=["frame_9L_z"])
    with pytest.raises(ValueError, match="not supported"):
        build(channels=["frame_1L_y"])
    with pytest.raises(ValueError, match="lateral body DOFs"):
        build(dofs=coach_filter_model.VERTICAL_DOFS)
    with pytest.raises(ValueError, match="model_error_acc"):
        build(model_error_acc=-1e-3)
    with pytest.raises(ValueError, match="sensor_noise_ms2"):
        build(sensor_noise_ms2=0.0)
    with pytest.raises(TypeError, match="GermanSpectrum"):
        build(spectrum=None)
    with pytest.raises(ValueError, match="speed_kmh"):
        build(-5.0)


# ---------------------------------------------------------------- bank on the simulator


@pytest.fixture(scope="module")
def simulated(coach):
    """Sc1 and Sc4 (1L at 10 %) on 800 m of section 5 at 100 km/h, same irregularities."""
    res = simulate_batch(coach, load_track("zmigrod"), load_irregularities("german_high", seed=0),
                         100.0, [None, {"1L": 0.1}], s_start_m=3300.0, s_end_m=4100.0)
    return {"Sc1": res[0], "Sc4": res[1]}


@pytest.fixture(scope="module")
def study_bank(coach):
    """The study's bank (conf/coach_observer/default.yaml) at the configured model error and
    the nominal payload (no nuisance estimate: quick)."""
    return make_bank("coach_observer.bank.noise_scales=[1.0]", "coach_observer.bank.payload_kg=[0.0]",
                     coach=coach)


STUDY_BAND_M = 5.0
"""The shortest irregularity wavelength of the `simulated` runs (the study's band)."""


def test_bank_finds_1L_at_10_percent_and_clears_the_nominal_vehicle(study_bank, simulated):
    faulty = study_bank.assess(simulated["Sc4"].acc, 100.0, 200.0, wavelength_min_m=STUDY_BAND_M)
    assert faulty.hypothesis == "Sc4" and faulty.category == 2
    nominal = study_bank.assess(simulated["Sc1"].acc, 100.0, 200.0, wavelength_min_m=STUDY_BAND_M)
    assert nominal.category == 0  # Sc1, Sc2 or Sc5: "good condition", not flagged
    # sensible ordering: on the faulty run, the more 1L's damping is reduced, the likelier
    ll = faulty.log_likelihood
    assert ll["Sc4"] > ll["Sc3"] > ll["Sc2"] > ll["Sc1"]
    # and on the nominal run the 10 % hypotheses are the least likely single-wheelset ones
    ll0 = nominal.log_likelihood
    assert min(ll0["Sc1"], ll0["Sc2"], ll0["Sc5"]) > max(ll0["Sc4"], ll0["Sc7"])


def test_robust_window_aggregate_ignores_a_local_event(study_bank, simulated):
    """A 1 s burst the linear model cannot explain (e.g. a flange impact) in one 100 m window
    leaves the robust verdict on the nominal run at "good condition"; the trimmed window
    likelihood barely moves where the plain sum does."""
    acc = simulated["Sc1"].acc.copy()
    base = study_bank.assess(acc, 100.0, 200.0, wavelength_min_m=STUDY_BAND_M)
    rng = np.random.default_rng(3)
    burst = slice(2900, 3100)  # inside one window (burn-in 600 samples, windows of 720)
    frames = [i for i, c in enumerate(CHANNELS) if c.startswith("frame_") and c.endswith("_z")]
    acc[burst, frames[:4]] += rng.normal(0.0, 1.0, (200, 4))
    hit = study_bank.assess(acc, 100.0, 200.0, wavelength_min_m=STUDY_BAND_M)
    assert base.category == 0 and hit.category == 0
    # the burst sits in one window: the robust aggregate moves far less than the sum
    d_med = abs(hit.log_likelihood["Sc1"] - base.log_likelihood["Sc1"])
    summing = copy.copy(study_bank)
    summing.aggregate = "sum"
    s0 = summing.assess(simulated["Sc1"].acc, 100.0, 200.0,
                        wavelength_min_m=STUDY_BAND_M).log_likelihood["Sc1"]
    s1 = summing.assess(acc, 100.0, 200.0, wavelength_min_m=STUDY_BAND_M).log_likelihood["Sc1"]
    assert d_med < 0.05 * abs(s1 - s0)


@pytest.mark.parametrize("noise_ms2", [0.05, 0.2])
def test_sensor_noise_estimate_recovers_a_known_added_noise(study_bank, simulated, noise_ms2):
    """White noise added to every channel of a noise-free run is read back from the PSD floor
    above the excitation band, per channel, within 20 %."""
    clean = study_bank.assess(simulated["Sc1"].acc, 100.0, 200.0, wavelength_min_m=STUDY_BAND_M)
    # the simulator's own content above the band (contact nonlinearity) is far below it
    assert np.all(clean.extra["sensor_noise_ms2"] < 0.2 * 0.05)
    rng = np.random.default_rng(11)
    noisy = simulated["Sc1"].acc + rng.normal(0.0, noise_ms2, simulated["Sc1"].acc.shape)
    got = study_bank.assess(noisy, 100.0, 200.0, wavelength_min_m=STUDY_BAND_M)
    sigma = got.extra["sensor_noise_ms2"]
    assert sigma.shape == (len(coach_filter_model.MODEL_CHANNELS),)
    np.testing.assert_allclose(sigma, noise_ms2, rtol=0.2)
    assert got.extra["sensor_noise_method"] == "psd_floor"


@pytest.fixture(scope="module")
def noisy_campaign(coach):
    """A small campaign as simulate=extended makes it: the 1 m band, sensor noise 0.05 m/s^2,
    two payloads the bank does not know (Sc1 at 3500 kg, Sc4 = 1L at 10 % at 1000 kg), 800 m
    of section 5 at 120 km/h."""
    cfg = {**load_config_group("irregularity", "german_high"), "wavelength_min_m": 1.0}
    irr = load_irregularities(cfg, seed=101)
    track = load_track("zmigrod")
    runs = {}
    for name, faults, payload in (("Sc1", None, 3500.0), ("Sc4", {"1L": 0.1}, 1000.0)):
        runs[name] = simulate_batch(coach, track, irr, 120.0, [faults], s_start_m=3300.0,
                                    s_end_m=4100.0, sensor_noise=0.05, rng=7,
                                    payload_kg=payload)[0]
    return runs


def test_bank_on_a_noisy_campaign_with_payload_finds_1L_and_clears_the_nominal(
        coach, noisy_campaign):
    bank = make_bank(coach=coach)   # the default bank: noise, payload, model error estimated
    faulty = bank.assess(noisy_campaign["Sc4"].acc, 120.0, 200.0, wavelength_min_m=1.0)
    assert faulty.hypothesis == "Sc4" and faulty.category == 2
    nominal = bank.assess(noisy_campaign["Sc1"].acc, 120.0, 200.0, wavelength_min_m=1.0)
    assert nominal.category == 0
    for a in (faulty, nominal):  # the noise the bank assumed is the noise in the data
        np.testing.assert_allclose(np.median(a.extra["sensor_noise_ms2"]), 0.05, rtol=0.2)
    # under the nominal hypothesis the payload estimate follows the data (grid 0/2000/4000)
    assert nominal.extra["nuisance"]["payload_kg"] >= 2000.0


def test_without_a_noise_band_the_likelihood_reads_the_sensor_noise(coach):
    """At 0.5 m and 120 km/h the rails excite up to 67 Hz: no band above it is left for the
    PSD floor (87-90 Hz). The noise level then comes from the likelihood: the 0.05 m/s^2 in
    the data within 20 %, and 1L at 10 % is found; with the floor alone (0.002 m/s^2) the
    filters trust noisy measurements and miss it (the robustness study's 5 underestimated
    passages at 0.5 m)."""
    cfg = {**load_config_group("irregularity", "german_high"), "wavelength_min_m": 0.5}
    irr = load_irregularities(cfg, seed=100)
    runs = simulate_batch(coach, load_track("zmigrod"), irr, 120.0, [None, {"1L": 0.1}],
                          s_start_m=3300.0, s_end_m=4100.0, sensor_noise=0.05, rng=5)
    bank = make_bank("coach_observer.bank.payload_kg=[0.0]", coach=coach)
    nominal = bank.assess(runs[0].acc, 120.0, 200.0, wavelength_min_m=0.5)
    assert nominal.extra["sensor_noise_method"] == kalman_bank.NO_BAND_LIKELIHOOD
    np.testing.assert_allclose(nominal.extra["sensor_noise_ms2"], 0.05, rtol=0.2)
    assert nominal.category == 0
    assert bank.assess(runs[1].acc, 120.0, 200.0, wavelength_min_m=0.5).category == 2
    floor = make_bank("coach_observer.bank.payload_kg=[0.0]",
                      "coach_observer.bank.sensor_noise.no_band=floor", coach=coach)
    alone = floor.assess(runs[1].acc, 120.0, 200.0, wavelength_min_m=0.5)
    assert alone.extra["sensor_noise_method"] == "fixed (no band)" and alone.category < 2


def test_nuisance_search_finds_the_vertex_of_a_parabola():
    cands = (0.0625, 0.25, 1.0, 4.0, 16.0)
    best = 0.7
    visits = []

    def evaluate(indices):
        visits.extend(indices)
        return [-(np.log(cands[i]) - np.log(best)) ** 2 for i in indices]

    scores = kalman_bank._hill_climb(len(cands), cands.index(1.0), evaluate)
    assert max(scores, key=scores.get) == cands.index(1.0)
    assert len(visits) == 3  # the start's neighbours bracket the maximum: no more evaluations
    got = kalman_bank._refined_candidate(cands, scores, log_scale=True)
    # exact for a parabola in log s, up to the rounding to 1/8 of the log spacing
    assert abs(np.log(got) - np.log(best)) <= np.log(4.0) / 16 + 1e-12
    # a maximum beyond the grid: the climb walks to the end and keeps it (no extrapolation)
    scores = kalman_bank._hill_climb(len(cands), 2, lambda idx: [cands[i] for i in idx])
    assert kalman_bank._refined_candidate(cands, scores, log_scale=True) == 16.0


def test_paired_aggregate_ignores_what_every_hypothesis_shares():
    """A per-window term common to every hypothesis (a rougher or smoother stretch of track,
    a few very loud windows) moves every hypothesis' paired aggregate by the same amount, so
    the decision does not change; the per-hypothesis trimmed mean cuts different windows per
    hypothesis and its differences move. A uniform offset per window counts n_windows times."""
    rng = np.random.default_rng(0)
    per_window = {k: rng.normal(0.0, 20.0, 40) for k in ("a", "b", "c")}
    common = rng.normal(-500.0, 300.0, 40)
    common[:6] -= 5000.0
    shifted = {k: v + common for k, v in per_window.items()}
    for kind, invariant in (("paired", True), ("trimmed", False)):
        before = kalman_bank._combine_hypotheses(per_window, kind, 0.2)
        after = kalman_bank._combine_hypotheses(shifted, kind, 0.2)
        d_before = np.array([before[k] - before["a"] for k in "bc"])
        d_after = np.array([after[k] - after["a"] for k in "bc"])
        assert np.allclose(d_before, d_after, atol=1e-9) == invariant, kind
    offset = kalman_bank._combine_hypotheses({"a": common + 2.0, "b": common}, "paired", 0.2)
    assert offset["a"] - offset["b"] == pytest.approx(80.0)


def test_bump_stops_engage_beyond_their_gap_with_the_table_slope(coach):
    d0, k0 = coach_filter_model.quasi_static_bump_stops(coach, coach_filter_model.BODY_MODEL_DOFS, 0.2)
    assert np.all(np.abs(d0) < coach.bump_table_m[0]) and np.all(k0 == 0.0)
    d1, k1 = coach_filter_model.quasi_static_bump_stops(coach, coach_filter_model.BODY_MODEL_DOFS, 1.53)
    assert np.all(np.abs(d1) > coach.bump_table_m[0])
    h = 1e-6  # tangent = derivative of the force law at the operating point
    fd = (coach.bump_stop_force(np.abs(d1) + h) - coach.bump_stop_force(np.abs(d1) - h)) / (2 * h)
    np.testing.assert_allclose(k1, fd, rtol=1e-6)
    # opposite curve direction: mirror deflections, same stiffness
    d2, k2 = coach_filter_model.quasi_static_bump_stops(coach, coach_filter_model.BODY_MODEL_DOFS, -1.53)
    np.testing.assert_allclose(d2, -d1, rtol=1e-9)
    np.testing.assert_allclose(k2, k1)


def test_assess_rejects_bad_input(study_bank):
    with pytest.raises(ValueError, match="acc must have shape"):
        study_bank.assess(np.zeros((100, 5)), 100.0, 200.0, wavelength_min_m=STUDY_BAND_M)
    with pytest.raises(ValueError, match="no sample left"):
        study_bank.assess(np.zeros((100, 36)), 100.0, 200.0, wavelength_min_m=STUDY_BAND_M)
    # the shaping filters follow the record's band: without one (and none configured) no model
    with pytest.raises(ValueError, match="wavelength_min_m"):
        study_bank.assess(np.zeros((2000, 36)), 100.0, 200.0)


# ---------------------------------------------------------------- config and app


def test_bank_is_built_from_the_config_with_the_scenarios(coach):
    bank = make_bank(coach=coach)
    assert [h.name for h in bank.hypotheses] == [f"Sc{i}" for i in range(1, 9)]
    assert bank.categories == {"Sc1": 0, "Sc2": 0, "Sc3": 1, "Sc4": 2, "Sc5": 0, "Sc6": 1,
                               "Sc7": 3, "Sc8": 4}
    assert bank.hypotheses[3].fractions()[0] == pytest.approx(0.1)
    # the track class is known: the model's spectrum is the irregularity group's
    assert bank.model_options["spectrum"].a_vertical == pytest.approx(GermanSpectrum.high().a_vertical)
    low = make_bank("irregularity=german_low", coach=coach).model_options["spectrum"]
    assert low.a_vertical == pytest.approx(GermanSpectrum.low().a_vertical)


def test_detect_builds_the_hypotheses_of_an_inline_mapping():
    cfg = compose_config("coach_observer.hypotheses={ok: {category: 0}, bad: {faults: {1L: 0.1}, "
                         "category: 2}}")
    bank = detect.build_bank(cfg)
    assert bank.categories == {"ok": 0, "bad": 2}
    assert bank.hypotheses[1].fractions() == (0.1,) + (1.0,) * 7


def test_vertical_ablation_reads_only_the_vertical_channels(coach):
    bank = make_bank("coach_observer=vertical", coach=coach)
    cols = bank.channel_index()
    assert [CHANNELS[c] for c in cols] == list(coach_filter_model.VERTICAL_CHANNELS)
    kf = bank.filter(bank.hypotheses[0], 100.0, 200.0, wavelength_min_m=STUDY_BAND_M)
    order = bank.model_options["lowpass_order"]
    assert kf.system.n_states == 2 * len(coach_filter_model.VERTICAL_DOFS) + 8 * (2 + order)
    assert kf.system.output_names == coach_filter_model.VERTICAL_CHANNELS
    # the study's bank reads the vertical and the axlebox lateral channels
    full = make_bank(coach=coach).channel_index()
    assert [CHANNELS[c] for c in full] == list(coach_filter_model.MODEL_CHANNELS)


def test_bank_rejects_incomplete_or_unknown_model_options(coach, model_options):
    scen = [Scenario("Sc1")]
    settings = {k: v for k, v in to_plain(compose_config().coach_observer.bank).items()
                if k not in ("_target_", "_convert_", "model_options")}
    incomplete = {k: v for k, v in model_options.items() if k != "sensor_noise_ms2"}
    with pytest.raises(ValueError, match="missing.*sensor_noise_ms2"):
        kalman_bank.KalmanFilterBank(coach, scen, model_options=incomplete, **settings)
    with pytest.raises(ValueError, match="lateral_acc_ms2"):
        kalman_bank.KalmanFilterBank(coach, scen, model_options={**model_options,
                                                                 "lateral_acc_ms2": 1.0}, **settings)
    with pytest.raises(TypeError, match="Scenario"):
        kalman_bank.KalmanFilterBank(coach, [{"name": "Sc1"}], model_options=model_options,
                                     **settings)
    bad = {**settings, "parameter_factors": {"primary.k_sideways_N_m": [0.9, 1.1]}}
    with pytest.raises(ValueError, match="k_sideways"):
        kalman_bank.KalmanFilterBank(coach, scen, model_options=model_options, **bad)
    with pytest.raises(ValueError, match="sensor_noise.method"):
        kalman_bank.KalmanFilterBank(coach, scen, model_options=model_options, **{
            **settings, "sensor_noise": {**settings["sensor_noise"], "method": "guess"}})
    with pytest.raises(ValueError, match="payload_kg"):
        kalman_bank.KalmanFilterBank(coach, scen, model_options=model_options,
                                     **{**settings, "payload_kg": [-100.0]})


def test_detect_app_scores_and_logs_like_a_classifier(tmp_path, simulated, sqlite_store):
    sections = [[int(s.number), float(s.start_m), float(s.end_m)]
                for s in load_track("zmigrod").sections]
    campaign = tmp_path / "raw" / "tiny"
    for name, cat in (("Sc1", 0), ("Sc4", 2)):
        r = simulated[name]
        meta = {"run_id": f"{name}_v100_seed0", "campaign": "tiny", "scenario": name,
                "category": cat, "damper_fractions": {"1L": 0.1} if cat else {},
                "speed_kmh": 100.0, "seed": 0, "fs_hz": 200.0, "sections": sections,
                "wavelength_min_m": STUDY_BAND_M}
        write_run(campaign / f"{name}.npz", {"time_s": r.time_s, "distance_m": r.distance_m,
                                             "acc": r.acc}, meta)
    uri = sqlite_store(tmp_path)
    cfg = compose_config(f"paths.raw_dir={tmp_path / 'raw'}", "coach_observer.campaign=tiny",
                         f"coach_observer.output_dir={tmp_path / 'out'}",
                         "coach_observer.bank.noise_scales=[1.0]",
                         "coach_observer.bank.payload_kg=[0.0]", f"tracking.uri={uri}",
                         f"tracking.artifact_location={tmp_path / 'art'}", root=tmp_path)
    os.environ.pop("MLFLOW_TRACKING_URI", None)
    out = detect.detect(cfg)
    table = out["table"]
    assert sorted(table["scenario"]) == ["Sc1", "Sc4"] and set(table["section"]) == {5}
    by = table.set_index("scenario")
    assert by.loc["Sc4", "predicted"] == 2 and by.loc["Sc1", "predicted"] == 0
    assert out["report"].metrics["cell_accuracy"] == 1.0
    assert (tmp_path / "out" / "coach_observer_table.md").is_file()
    run = MlflowClient(uri).get_run(out["run_id"])
    assert run.data.tags["damperml.kind"] == "model_based"
    assert run.data.metrics["test_scenario_accuracy"] == 1.0
    exp = MlflowClient(uri).get_experiment(run.info.experiment_id)
    assert exp.name == cfg.tracking.experiment_name  # the classifiers' experiment
