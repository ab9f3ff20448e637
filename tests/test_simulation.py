"""Time-domain simulator: closed forms on ideal tracks, rail following, an independent solver."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from damperml.channels import CHANNELS
from damperml.sim.irregularity import TrackIrregularities
from damperml.sim.simulation import (
    INPUT_ERROR_LIMIT,
    InputProfile,
    input_grid_m,
    nonlinear_forces,
    reference_solve_ivp,
    simulate,
    simulate_batch,
    spline_error_bound,
)
from damperml.sim.track import load_track
from damperml.sim.vehicle import INPUT_NAMES, load_vehicle, sensor_matrices

G = 9.81
B0 = 0.75


class ConstantCurve:
    """Stand-in layout: one curve (or tangent) of constant curvature and cant everywhere."""

    def __init__(self, radius_m=None, cant_m=0.0, length_m=400.0):
        self.k = 0.0 if radius_m is None else 1.0 / radius_m
        self.c = cant_m
        self.length_m = length_m

    def curvature(self, s):
        return np.full(np.shape(s), self.k)

    def cant(self, s):
        return np.full(np.shape(s), self.c)

    def heading(self, s):
        return self.k * np.asarray(s, dtype=float)


class BadIrregularity:
    """Irregularity object with a value that is non-finite or absurd (1 m) beyond 30 m."""

    def __init__(self, value):
        self.value = value

    def evaluate(self, s):
        s = np.asarray(s, dtype=float)
        bad = np.where(s > 30.0, self.value, 0.0)
        zero = np.zeros_like(s)
        out = {f"{c}{d}": zero for c in ("z_left", "z_right", "y_left", "y_right")
               for d in ("", "_d1", "_d2")}
        out["y_left"] = out["y_right"] = bad
        return out


@pytest.fixture(scope="module")
def coach():
    return load_vehicle()


@pytest.fixture(scope="module")
def zmigrod():
    return load_track("zmigrod")


def test_straight_ideal_track_gives_no_motion(coach):
    r = simulate(coach, ConstantCurve(), None, 160.0, s_end_m=60.0)
    assert r.acc.shape == (len(r.time_s), len(CHANNELS)) == (int(60 / (160 / 3.6) * 200) + 1, 36)
    assert np.abs(r.acc).max() < 1e-9
    assert not r.extra["flange_contact"].any()
    assert np.allclose(r.extra["wheel_force_z_N"], coach.static_wheel_load_N, rtol=1e-9)
    assert np.allclose(r.distance_m, r.time_s * 160 / 3.6)


@pytest.mark.parametrize("speed_kmh", [100.0, 160.0])
def test_steady_curve_quasi_static_lateral_acceleration(coach, speed_kmh):
    radius, cant = 600.0, 0.15
    r = simulate(coach, ConstantCurve(radius, cant), None, speed_kmh, s_start_m=20, s_end_m=60.0)
    v = speed_kmh / 3.6
    a_nc = v**2 / radius - G * cant / (2 * B0)
    for ch in ("carbody_1_y", "carbody_2_y", "frame_1L_y", "axlebox_4R_y"):
        assert r.acc[:, CHANNELS.index(ch)].mean() == pytest.approx(a_nc, rel=2e-3), ch
    vertical = [i for i, c in enumerate(CHANNELS) if c.endswith("_z")]
    assert np.abs(r.acc[:, vertical]).max() < 1e-6  # steady: no vertical acceleration
    # vertical equilibrium: the wheel loads carry the weight
    assert r.extra["wheel_force_z_N"].sum(axis=1) == pytest.approx(coach.total_mass_kg * G, rel=1e-6)
    # lateral equilibrium: the rails' lateral forces balance m * a_nc of the whole vehicle
    assert r.extra["wheel_force_y_N"].sum(axis=1).mean() == pytest.approx(
        coach.total_mass_kg * a_nc, rel=0.02)
    # the stiff primary yaw keeps the bogies from steering: the leading wheelset of each bogie
    # runs on its outer (right) flange in R = 600 m; at 160 km/h (a_nc ~ 2.3 m/s^2) the
    # trailing ones too; an inner (left) flange never touches
    flange = r.extra["flange_contact"]
    assert flange[:, [1, 5]].all() and not flange[:, [0, 2, 4, 6]].any()
    assert flange[:, [3, 7]].all() if speed_kmh == 160.0 else not flange[:, [3, 7]].any()


def test_axlebox_vertical_follows_the_rail(coach, zmigrod):
    irr = TrackIrregularities(seed=3)
    speed = 100.0
    r = simulate(coach, zmigrod, irr, speed, s_start_m=3100, s_end_m=3140)
    v = speed / 3.6
    x1 = coach.bodies["ws1"].x_m
    rails = irr.evaluate(r.distance_m + x1)
    zc = 0.5 * (rails["z_left_d2"] + rails["z_right_d2"])
    roll = (rails["z_left_d2"] - rails["z_right_d2"]) / (2 * B0)
    expected_left = v**2 * (zc + 1.0 * roll)  # axlebox 1.0 m left of the centreline
    got = r.acc[:, CHANNELS.index("axlebox_1L_z")]
    assert np.abs(got - expected_left).max() < 0.01 * np.abs(expected_left).max()
    assert np.corrcoef(got, expected_left)[0, 1] > 0.9999


def test_integrator_matches_solve_ivp_radau_in_flange_contact(coach, zmigrod):
    """Same equations, Radau at rtol 1e-7: curve at 160 km/h (leading wheelset flanging),
    irregularities, damper 1L at 10 %. Tolerance: 1 % of each state's range (default 8
    substeps), and the error falls by > 3x with twice the substeps (second order)."""
    irr = TrackIrregularities(seed=1)
    kw = {"s_start_m": 600.0, "s_end_m": 610.0}
    fr = {"1L": 0.1}
    t_ref, x_ref = reference_solve_ivp(coach, zmigrod, irr, 160.0, fr, rtol=1e-7, atol=1e-9, **kw)
    rng_ = np.abs(x_ref).max(axis=0) + 1e-12
    errs = []
    for sub in (8, 16):
        r = simulate(coach, zmigrod, irr, 160.0, fr, substeps=sub, keep_states=True, **kw)
        assert np.allclose(r.time_s, t_ref)
        errs.append((np.abs(r.states - x_ref).max(axis=0) / rng_).max())
        if sub == 8:
            assert r.extra["flange_contact"][:, 1].all()
            lat = CHANNELS.index("carbody_1_y")
            # cant deficiency 2.31 m/s^2 plus the alignment-driven sway over 0.23 s
            assert abs(r.acc[:, lat].mean() - ((160 / 3.6) ** 2 / 600 - G * 0.15 / 1.5)) < 0.5
    assert errs[0] < 0.01, errs
    assert errs[1] < errs[0] / 3, errs
    _check_etd3(coach, zmigrod, irr, fr, kw, x_ref, rng_, errs[0])


def _check_etd3(model, layout, irr, fr, kw, x_ref, rng_, err_etd2_8):
    """The third-order schemes on the same reference. etd3: at 4 substeps more accurate than
    etd2 at 8, at 8 more than 5x more accurate (measured 6.8x linear, 9.7x profile), and
    faster than second order from 4 to 8 substeps (4.9x and 7.1x measured; etd2's is 3.7-3.8x:
    the inputs' first-order hold, second order, keeps it from 8x). etd3_pec (the study's
    default at 5): at 5 more accurate than etd2 at 8 (5.3e-4 vs 8.4e-4 linear, 1.4e-3 vs
    2.1e-3 profile), at 8 more than 4x (5.0x, 5.7x)."""
    errs = {}
    for integrator, sub in (("etd3", 4), ("etd3", 8), ("etd3_pec", 5), ("etd3_pec", 8)):
        r = simulate(model, layout, irr, 160.0, fr, substeps=sub, keep_states=True,
                     integrator=integrator, **kw)
        assert r.meta["integrator"] == integrator
        errs[integrator, sub] = (np.abs(r.states - x_ref).max(axis=0) / rng_).max()
    assert errs["etd3", 4] < err_etd2_8 and errs["etd3", 8] < err_etd2_8 / 5, (errs, err_etd2_8)
    assert errs["etd3", 4] / errs["etd3", 8] > 4.5, errs
    assert errs["etd3_pec", 5] < err_etd2_8 and errs["etd3_pec", 8] < err_etd2_8 / 4, errs


def test_batch_equals_single_runs_and_faults_matter(coach, zmigrod):
    irr = TrackIrregularities(seed=2)
    kw = {"s_start_m": 6500.0, "s_end_m": 6530.0}
    nominal, faulty = simulate_batch(coach, zmigrod, irr, 160.0, [None, {"1L": 0.1, "1R": 0.1}], **kw)
    single = simulate(coach, zmigrod, irr, 160.0, {"1L": 0.1, "1R": 0.1}, **kw)
    assert np.allclose(single.acc, faulty.acc, rtol=1e-10, atol=1e-12)
    frame = CHANNELS.index("frame_1L_z")
    rear = CHANNELS.index("frame_4L_z")
    d_front = np.std(faulty.acc[:, frame] - nominal.acc[:, frame]) / np.std(nominal.acc[:, frame])
    d_rear = np.std(faulty.acc[:, rear] - nominal.acc[:, rear]) / np.std(nominal.acc[:, rear])
    assert d_front > 0.01 and d_rear < d_front / 5  # the fault shows where the damper is
    arrays = faulty.arrays()
    assert arrays["acc"].shape == faulty.acc.shape and list(arrays["channels"]) == list(CHANNELS)
    for key in ("wheel_force_y_N", "wheel_force_z_N", "creep_force_x_N", "creep_force_y_N",
                "creepage_x", "creepage_y", "flange_contact"):
        assert arrays[key].shape == (len(faulty.time_s), 8)


def test_sensor_noise_level(coach):
    clean = simulate(coach, ConstantCurve(), None, 100.0, s_end_m=50.0)
    noisy = simulate(coach, ConstantCurve(), None, 100.0, s_end_m=50.0, sensor_noise=0.05, rng=1)
    assert np.std(noisy.acc - clean.acc) == pytest.approx(0.05, rel=0.05)


def test_sensor_points_move_with_their_bodies(coach):
    sq, sr, _ = sensor_matrices(coach)
    carbody_y = CHANNELS.index("carbody_1_y")
    assert sq[carbody_y, coach.idx("carbody_y")] == 1.0
    assert sq[carbody_y, coach.idx("carbody_yaw")] == pytest.approx(coach.a_bogie)
    ax = CHANNELS.index("axlebox_2R_z")
    assert sr[ax, 2] == 1.0 and sr[ax, 3] == pytest.approx(-1.0)  # z - 1.0 m * roll


def test_bad_inputs_raise(coach, zmigrod):
    track = ConstantCurve()
    with pytest.raises(ValueError, match="speed_kmh"):
        simulate(coach, track, None, 0.0, s_end_m=10)
    with pytest.raises(ValueError, match="critical"):
        simulate(coach, track, None, 300.0, s_end_m=10)
    with pytest.raises(ValueError, match="unknown damper"):
        simulate(coach, track, None, 100.0, {"9L": 0.5}, s_end_m=10)
    with pytest.raises(ValueError, match=r"outside \[0"):
        simulate(coach, track, None, 100.0, {"1L": 1.7}, s_end_m=10)
    with pytest.raises(ValueError, match="segment"):
        simulate(coach, track, None, 100.0, s_start_m=50.0, s_end_m=10.0)
    with pytest.raises(ValueError, match="fs_hz"):
        simulate(coach, track, None, 100.0, s_end_m=10, fs_hz=0)
    with pytest.raises(ValueError, match="non-finite"):
        simulate(coach, track, BadIrregularity(np.nan), 100.0, s_end_m=60.0)
    with pytest.raises(ValueError, match="integrator = 'rk4'"):
        simulate(coach, track, None, 100.0, s_end_m=10, integrator="rk4")
    with pytest.raises(RuntimeError, match="Sc9.*diverged"):
        simulate_batch(coach, track, BadIrregularity(1.0), 100.0, [None], s_end_m=60.0,
                       run_names=["Sc9"])


def test_output_forces_belong_to_the_output_states(profile_coach, zmigrod):
    """The wheel forces of a run come from the step loop's own evaluations; they equal the
    contact re-evaluated at the stored states and inputs, sample by sample (an off-by-one
    sample would differ by a step's change), and the last sample's (evaluated apart) too."""
    from damperml.sim.simulation import _contact_law

    irr = TrackIrregularities(seed=1)
    kw = {"s_start_m": 598.0, "s_end_m": 604.0}
    for integrator, sub in (("etd2", 8), ("etd3", 4), ("etd3_pec", 5)):
        r = simulate(profile_coach, zmigrod, irr, 160.0, {"2R": 0.5}, keep_states=True,
                     substeps=sub, integrator=integrator, **kw)
        m = profile_coach.with_damper_fractions({"2R": 0.5})
        W = InputProfile(m, zmigrod, irr, 160.0 / 3.6, kw["s_start_m"], kw["s_end_m"])(
            r.distance_m)[0]
        _, det = nonlinear_forces(m, r.states, W, _contact_law(m, 160.0 / 3.6),
                                  return_details=True)
        n = len(r.time_s)
        got = r.extra["creep_force_y_N"]
        want = det.reshape(n, 8, 8)[:, :, 1]
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-6 * np.abs(want).max())
        assert np.abs(np.diff(want, axis=0)).max() > 1e3 * 1e-6 * np.abs(want).max()


def test_input_profile_curve_geometry(coach):
    """Track-frame offsets of a body at distance a on a constant curve: kappa a^2/2, kappa a."""
    k = 1 / 600
    prof = InputProfile(coach, ConstantCurve(600.0), None, 30.0, 100.0, 120.0)
    w, _, _ = prof(np.array([110.0]))
    a = coach.bodies["ws1"].x_m
    assert w[0, INPUT_NAMES.index("ws1_frame_y")] == pytest.approx(k * a**2 / 2, rel=1e-3)
    assert w[0, INPUT_NAMES.index("ws1_frame_yaw")] == pytest.approx(k * a, rel=1e-6)
    assert w[0, INPUT_NAMES.index("carbody_anc")] == pytest.approx(30.0**2 * k)


def test_s_curve_outer_wheel_flanges_and_stays_below_nadal(coach):
    from damperml.analysis import nadal_limit

    layout = load_track("s_curve")
    nominal = simulate(coach, layout, None, 50.0)
    s = nominal.distance_m + coach.bodies["ws1"].x_m  # leading wheelset position
    flange = nominal.extra["flange_contact"]
    left_curve = (s > 20) & (s < 35)   # curve to the left: outer wheel 1R
    right_curve = (s > 66) & (s < 81)  # curve to the right: outer wheel 1L
    assert flange[left_curve, 1].all() and not flange[left_curve, 0].any()
    assert flange[right_curve, 0].all() and not flange[right_curve, 1].any()
    yq = np.abs(nominal.extra["wheel_force_y_N"][:, :2] / nominal.extra["wheel_force_z_N"][:, :2])
    assert yq.max() < nadal_limit(70.0, 0.3)


def test_eigenvalue_figure_has_all_eigenvalues(coach):
    from damperml.sim.vehicle import eigenvalue_figure

    faulty = coach.with_damper_fractions({"1L": 0.1, "1R": 0.1})
    fig = eigenvalue_figure(coach, faulty, 160.0)
    ax_re, ax_im = fig.axes
    assert [len(line.get_xdata()) for line in ax_re.lines] == [52, 52]
    assert [len(line.get_xdata()) for line in ax_im.lines] == [26, 26]


def test_payload_adds_carbody_weight_and_is_in_the_meta(coach):
    track = ConstantCurve(600.0, 0.15)
    kw = {"s_start_m": 20.0, "s_end_m": 40.0}
    empty, loaded = (simulate(coach, track, None, 100.0, payload_kg=p, **kw) for p in (0.0, 2000.0))
    for run, payload in ((empty, 0.0), (loaded, 2000.0)):
        assert run.meta["payload_kg"] == payload
        weight = (coach.total_mass_kg + payload) * G
        assert run.extra["wheel_force_z_N"].sum(axis=1) == pytest.approx(weight, rel=1e-6)
        # the cant deficiency does not depend on the mass
        a_nc = (100 / 3.6) ** 2 / 600 - G * 0.15 / 1.5
        assert run.acc[:, CHANNELS.index("carbody_1_y")].mean() == pytest.approx(a_nc, rel=2e-3)
    # the critical speed is the loaded configuration's (the payload changes the wheel loads,
    # hence the creep and gravitational stiffness): 250.4 km/h empty, 252.8 with 2 t
    assert empty.meta["critical_speed_kmh"] == pytest.approx(250.4, abs=0.1)
    assert loaded.meta["critical_speed_kmh"] == pytest.approx(252.8, abs=0.1)
    assert empty.meta["s_end_m"] == pytest.approx(40.0, abs=100 / 3.6 / 200)
    with pytest.raises(ValueError, match=r"payload_kg = -1\.0"):
        simulate(coach, track, None, 100.0, payload_kg=-1.0, **kw)


# ---------------------------------------------------------------- input grid (issue 9)


@pytest.mark.parametrize("points_per_wavelength", [2, 4, 8, 20])
def test_spline_error_bound_is_the_worst_error_of_a_cubic_spline(points_per_wavelength):
    """cos + i sin through a uniform grid: the largest |spline - exact| is the bound."""
    grid_m, wavelength = 0.25, 0.25 * points_per_wavelength
    s = np.arange(-40.0, 40.0 + grid_m, grid_m)
    omega = 2 * np.pi / wavelength
    x = np.linspace(-5.0, 5.0, 40_001)  # far from the ends
    spline = CubicSpline(s, np.cos(omega * s))(x) + 1j * CubicSpline(s, np.sin(omega * s))(x)
    measured = np.abs(spline - np.exp(1j * omega * x)).max()
    assert measured == pytest.approx(spline_error_bound(wavelength, grid_m), rel=1e-3)


def test_input_grid_follows_the_shortest_wavelength():
    assert input_grid_m(5.0) == input_grid_m(None) == 0.25  # the study's grid, unchanged
    assert input_grid_m(1.0) == 0.125 and input_grid_m(0.5) == 0.0625
    assert spline_error_bound(0.5, input_grid_m(0.5)) < 0.0012
    # the fixed 0.25 m grid could not carry 1 m (2.8 %) or 0.5 m (100 %) waves
    assert spline_error_bound(1.0, 0.25) > INPUT_ERROR_LIMIT
    assert spline_error_bound(0.5, 0.25) == pytest.approx(1.0, abs=1e-9)


def test_rail_inputs_follow_irregularities_down_to_half_a_metre(coach):
    irr = TrackIrregularities(wavelength_min_m=0.5, seed=5)
    v = 160 / 3.6
    prof = InputProfile(coach, ConstantCurve(), irr, v, 100.0, 130.0)
    assert prof.grid_m == 0.0625
    s_c = np.linspace(100.0, 130.0, 4801)  # 6.25 mm: between the grid points too
    _, rail, _ = prof(s_c)
    exact = irr.evaluate(s_c + coach.bodies["ws1"].x_m)
    expected = v**2 * 0.5 * (exact["z_left_d2"] + exact["z_right_d2"])
    # each harmonic errs by at most the bound, so the sum by at most bound * sum of amplitudes
    worst = spline_error_bound(0.5, prof.grid_m) * v**2 * 0.5 * sum(
        np.sum(irr.amplitude[c] * irr.omega[c] ** 2) for c in ("z_left", "z_right"))
    assert np.abs(rail[:, 0] - expected).max() <= worst
    assert np.abs(rail[:, 0] - expected).max() < 2e-3 * np.abs(expected).max()


def test_a_grid_too_coarse_for_the_irregularities_is_an_error(coach):
    irr = TrackIrregularities(wavelength_min_m=0.5, seed=5)
    with pytest.raises(ValueError, match=r"grid_m = 0\.25 m cannot represent .* shortest "
                                         r"wavelength 0\.5 m.*100\.0 %.*0\.0625 m"):
        InputProfile(coach, ConstantCurve(), irr, 30.0, 100.0, 120.0, grid_m=0.25)
    # fine enough for the study's 5 m
    InputProfile(coach, ConstantCurve(), TrackIrregularities(seed=5), 30.0, 100.0, 120.0, grid_m=0.25)


def test_waves_down_to_1_m_excite_the_bogie_frames_above_7_hz(coach, zmigrod):
    """At 160 km/h 5 m waves stop at 8.9 Hz, 1 m waves reach 44 Hz: the frames' vertical
    energy above 7 Hz (bogie bounce and pitch) grows 6-10 fold over 200 m (seeds 0-3), about
    8 fold over 1 km (docs/track.md)."""
    from scipy.signal import welch

    frames = [CHANNELS.index(f"frame_{w}_z") for w in ("1L", "2R", "3L", "4R")]
    energy = {}
    for wavelength_min in (5.0, 1.0):
        irr = TrackIrregularities(wavelength_min_m=wavelength_min, seed=0, lateral_rails="common")
        run = simulate(coach, zmigrod, irr, 160.0, s_start_m=2520.0, s_end_m=2720.0)
        f, p = welch(run.acc[:, frames], fs=200.0, nperseg=256, axis=0)
        energy[wavelength_min] = np.sum(p[f > 7.0]) * (f[1] - f[0])
    assert energy[1.0] > 3.0 * energy[5.0], energy


# -- contact models --------------------------------------------------------------------------

# acc (axlebox_1L_z, frame_1L_z, frame_1R_y, carbody_1_y, carbody_2_z) and Y of wheels 1L, 1R
# every 45th sample of the linear default's run below, recorded before the real-profile
# contact was added (issue 13): the default must stay bit-identical (here to 1e-9, leaving
# room for another BLAS only)
LINEAR_ACC = np.array([
    [5.4637064194363261e-01, -3.9339198565357948e-13, 2.3111810699603677e+00,
     2.3111810699585358e+00, -3.4960542122659430e-17],
    [-1.4605972299417984e+00, 1.0278412859933337e+00, 4.7463098760118125e+00,
     1.6297062230411730e+00, -1.4271975582211455e-01],
    [-1.2235852890014880e+00, 3.1883463578357096e-01, 1.8727085468417788e+00,
     3.2085456580085174e+00, -1.0624478687421419e-01],
    [-1.0300905850219457e+00, -8.5432627867513289e-01, 1.3673602785797370e+00,
     2.1092101613800582e+00, 3.0217987054443796e-01],
    [-7.6219129375106309e-01, -8.7282835596892350e-01, 3.0619593458549557e+00,
     2.9224893349294376e+00, 3.5411930461791646e-01]])
LINEAR_Y = np.array([[-978.2808510931036, 15493.349977815713],
                     [-5516.741087004023, 21628.99512700983],
                     [26.49216432756434, 17174.53960313604],
                     [-1482.27213894953, 12009.832258460503],
                     [196.9802470056721, 21072.591134718474]])


def test_linear_default_contact_is_unchanged(coach, zmigrod):
    assert coach.contact_model == "linear" and coach.profile_contact is None
    r = simulate(coach, zmigrod, TrackIrregularities(seed=5), 160.0, {"1L": 0.1},
                 s_start_m=600.0, s_end_m=640.0)
    idx = [CHANNELS.index(c) for c in ("axlebox_1L_z", "frame_1L_z", "frame_1R_y", "carbody_1_y",
                                       "carbody_2_z")]
    np.testing.assert_allclose(r.acc[::45][:, idx], LINEAR_ACC, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(r.extra["wheel_force_y_N"][::45][:, :2], LINEAR_Y, rtol=1e-9)


@pytest.fixture(scope="module")
def profile_coach():
    return load_vehicle("manchester_coach_profile")


def test_profile_contact_straight_ideal_track_stays_centred(profile_coach):
    r = simulate(profile_coach, ConstantCurve(), None, 160.0, s_end_m=60.0, keep_states=True)
    assert np.abs(r.states).max() < 1e-9 and np.abs(r.acc).max() < 1e-9
    assert not r.extra["flange_contact"].any()
    y = r.extra["wheel_force_y_N"]
    # each tread's normal force and spin creep on the wheel, mirror-equal on both wheels
    assert np.abs(y[:, 0::2] + y[:, 1::2]).max() < 1e-6 and np.abs(y).max() > 10.0
    assert np.abs(r.extra["creep_force_x_N"]).max() < 1e-6  # no creepage: no creep force


@pytest.mark.parametrize("speed_kmh", [100.0, 160.0])
def test_profile_contact_steady_curve_balances_the_vehicle(profile_coach, speed_kmh):
    radius, cant = 600.0, 0.15
    r = simulate(profile_coach, ConstantCurve(radius, cant), None, speed_kmh, s_start_m=20,
                 s_end_m=60.0)
    v = speed_kmh / 3.6
    a_nc = v**2 / radius - G * cant / (2 * B0)
    assert r.acc[:, CHANNELS.index("carbody_1_y")].mean() == pytest.approx(a_nc, rel=2e-3)
    assert r.extra["wheel_force_z_N"].sum(axis=1) == pytest.approx(
        profile_coach.total_mass_kg * G, rel=1e-6)
    # lateral equilibrium with the real contact: the rails' forces carry m a_nc
    assert r.extra["wheel_force_y_N"].sum(axis=1).mean() == pytest.approx(
        profile_coach.total_mass_kg * a_nc, rel=0.02)
    # the leading wheelsets run on their outer (right) flange, the inner ones never do
    flange = r.extra["flange_contact"]
    assert flange[:, [1, 5]].all() and not flange[:, [0, 2, 4, 6]].any()


def test_profile_integrator_matches_solve_ivp_radau(profile_coach, zmigrod):
    """The profile contact's forces in the same integrator against Radau on the same equations
    (curve at 160 km/h, every wheelset on its flange, irregularities): 0.21 % of the worst
    state's range (a yaw rate) at the default 8 substeps, 0.05 % at 16 (docs/vehicle.md);
    second order: the error falls by > 3x per doubling."""
    irr = TrackIrregularities(seed=1)
    kw = {"s_start_m": 600.0, "s_end_m": 606.0}
    t_ref, x_ref = reference_solve_ivp(profile_coach, zmigrod, irr, 160.0, None, rtol=1e-7,
                                       atol=1e-9, **kw)
    rng_ = np.abs(x_ref).max(axis=0) + 1e-12
    errs = []
    for sub in (8, 16):
        r = simulate(profile_coach, zmigrod, irr, 160.0, None, keep_states=True, substeps=sub,
                     **kw)
        assert r.extra["flange_contact"][:, 1].all()
        errs.append((np.abs(r.states - x_ref).max(axis=0) / rng_).max())
    assert errs[0] < 0.01 and errs[1] < errs[0] / 3, errs
    _check_etd3(profile_coach, zmigrod, irr, None, kw, x_ref, rng_, errs[0])


def test_importing_the_simulator_deletes_and_writes_nothing(tmp_path):
    """Importing damperml.sim.simulation leaves every file of the package as it was, even
    compiled-kernel cache files older than contact.py (the import used to delete those)."""
    import os
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    import damperml

    pkg = tmp_path / "damperml"
    shutil.copytree(Path(damperml.__file__).parent, pkg,
                    ignore=shutil.ignore_patterns("__pycache__"))
    cache = pkg / "sim" / "__pycache__"
    cache.mkdir()
    stale = [cache / f"simulation._integrate_chunk-1.py{sys.version_info[0]}{sys.version_info[1]}"
                      f".{ext}" for ext in ("nbi", "1.nbc")]
    for f in stale:
        f.write_bytes(b"stale")
        os.utime(f, (1.0e9, 1.0e9))  # 2001: older than any contact.py

    def snapshot():
        return {str(p.relative_to(tmp_path)): (p.stat().st_size, p.stat().st_mtime_ns)
                for p in tmp_path.rglob("*") if p.is_file()}

    before = snapshot()
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "PYTHONDONTWRITEBYTECODE": "1"}
    env.pop("NUMBA_CACHE_DIR", None)
    subprocess.run([sys.executable, "-c", "import damperml.sim.simulation"], env=env, check=True,
                   cwd=tmp_path)
    assert snapshot() == before


def test_kernel_cache_is_keyed_on_the_contact_law_source(monkeypatch):
    """The compiled kernels inline contact.py: a change of its source changes their cache
    key, so a stale kernel cannot be loaded (no file needs deleting)."""
    from numba.core.registry import cpu_target

    from damperml.sim import simulation as sim

    for kernel in (sim._integrate_chunk, sim._nl_rows, sim._contact_details):
        assert isinstance(kernel._cache, sim._KernelCache)
    cache = sim._integrate_chunk._cache
    sig = ("any signature",)
    codegen = cpu_target.target_context.codegen()
    key = cache._index_key(sig, codegen)
    assert key[-1] == sim._dependency_digest()
    monkeypatch.setattr(sim, "_dependency_digest", lambda: "contact.py edited")
    assert cache._index_key(sig, codegen) != key
    assert cache._index_key(sig, codegen)[:-1] == key[:-1]
