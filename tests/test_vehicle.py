"""Coach model: assembly, rigid-body consistency, eigenfrequencies, fault sensitivity, stability."""

import numpy as np
import pytest
from conftest import compose_config
from scipy.optimize import linear_sum_assignment

from damperml.scenarios import DAMPERS
from damperml.sim.simulation import critical_speed_kmh, max_real_part
from damperml.sim.vehicle import (
    BODIES,
    DOF_NAMES,
    INPUT_NAMES,
    N_DOF,
    CoachModel,
    load_vehicle,
    modes,
)


@pytest.fixture(scope="module")
def coach() -> CoachModel:
    return CoachModel.from_config(compose_config().vehicle)


def _ext(model, **values):
    v = np.zeros(model.n_ext)
    for name, val in values.items():
        if name in DOF_NAMES:
            v[DOF_NAMES.index(name)] = val
        else:
            v[N_DOF + INPUT_NAMES.index(name)] = val
    return v


def test_static_wheel_load_and_mass(coach):
    total = 32000 + 2 * 2615 + 4 * 1813
    assert coach.total_mass_kg == pytest.approx(total)
    assert 8 * coach.static_wheel_load_N == pytest.approx(total * 9.81)
    q0, qx, qw = coach.wheel_load_matrices()
    assert q0 == pytest.approx(54.5e3, rel=1e-3)
    # a rigid vertical lift of the whole vehicle (rails included) changes no wheel load
    lift = _ext(coach, **{f"{b}_z": 1e-3 for b in BODIES[:3]}, **{f"ws{i}_z": 1e-3 for i in range(1, 5)})
    x = np.concatenate([lift[:N_DOF], np.zeros(N_DOF)])
    w = np.concatenate([lift[N_DOF:], np.zeros(len(INPUT_NAMES))])
    assert np.abs(qx @ x + qw @ w).max() < 1e-6


def test_matrices_symmetric_and_rigid_body_modes_free(coach):
    assert np.allclose(coach.K_ext, coach.K_ext.T) and np.allclose(coach.C_ext, coach.C_ext.T)
    assert np.linalg.eigvalsh(coach.C_ext).min() > -1e-6 * np.abs(coach.C_ext).max()
    # rigid motions of the whole vehicle deflect no suspension element
    lateral = _ext(coach, **{f"{b}_y": 1.0 for b in BODIES})
    yaw = _ext(coach, **{f"{b}_yaw": 1.0 for b in BODIES},
               **{f"{b}_y": coach.bodies[b].x_m for b in BODIES})
    roll = _ext(coach, **{f"{b}_roll": 1.0 for b in BODIES[:3]},
                **{f"ws{i}_roll": 1.0 for i in range(1, 5)},
                **{f"{b}_y": -coach.bodies[b].z_m for b in BODIES})
    # pitch about a transverse axis at axle height (the wheelsets have no x freedom)
    pitch = _ext(coach, **{f"{b}_pitch": 1.0 for b in BODIES[:3]},
                 **{f"{b}_x": coach.bodies[b].z_m - coach.h_axle for b in BODIES[:3]},
                 **{f"{b}_z": -coach.bodies[b].x_m for b in BODIES})
    for mode in (lateral, yaw, roll, pitch):
        assert np.abs(coach.K_ext @ mode).max() < 1e-6 * np.abs(coach.K_ext).max()
    # the same rigid motion expressed by the track frames instead of the bodies: also free
    frame_yaw = _ext(coach, **{f"{b}_frame_yaw": 1.0 for b in BODIES},
                     **{f"{b}_frame_y": coach.bodies[b].x_m for b in BODIES})
    assert np.abs(coach.K_ext @ frame_yaw).max() < 1e-6 * np.abs(coach.K_ext).max()


def _find(table, name):
    hits = [m for m in table if m["name"].startswith(name)]
    assert hits, f"no mode named {name!r}: {[m['name'] for m in table]}"
    return hits


def test_eigenfrequencies_where_the_parameters_put_them(coach):
    table = modes(coach, 100.0)
    k_sec = 4 * 430e3
    k_pri = 8 * 1220e3
    k_series = 1 / (1 / k_sec + 1 / k_pri)
    f_bounce = np.sqrt(k_series / 32000) / (2 * np.pi)
    assert _find(table, "carbody bounce")[0]["natural_frequency_hz"] == pytest.approx(f_bounce, rel=0.05)
    # rough uncoupled estimates of the reference note, with bands for the coupling
    bands = {"carbody pitch": (1.1, 1.5), "carbody lower sway": (0.45, 0.75),
             "carbody upper sway": (0.95, 1.45), "bogie bounce": (6.5, 8.5),
             "bogie pitch": (10.5, 13.0)}
    for name, (lo, hi) in bands.items():
        for m in _find(table, name):
            assert lo <= m["natural_frequency_hz"] <= hi, (name, m)
    # bogie bounce vs the uncoupled estimate sqrt((4 k_pri + 2 k_sec) / m_bogie) / 2 pi
    f_bb = np.sqrt((4 * 1220e3 + 2 * 430e3) / 2615) / (2 * np.pi)
    assert _find(table, "bogie bounce")[0]["natural_frequency_hz"] == pytest.approx(f_bb, rel=0.05)


def _matched(nominal, faulty, speed=160.0):
    a, b = modes(nominal, speed), modes(faulty, speed)
    ea = np.array([m["eigenvalue"] for m in a])
    eb = np.array([m["eigenvalue"] for m in b])
    r, c = linear_sum_assignment(np.abs(ea[:, None] - eb[None, :]))
    return [(a[i], b[j]) for i, j in zip(r, c)]


def test_fault_on_damper_1L_changes_only_the_leading_bogie_vertical_modes(coach):
    faulty = coach.with_damper_fractions({"1L": 0.1})
    pairs = _matched(coach, faulty)
    changed = []
    for nom, flt in pairs:
        rel = abs(flt["damping_ratio"] - nom["damping_ratio"]) / max(nom["damping_ratio"], 1e-9)
        if nom["name"].startswith("carbody") or "(bogie 2)" in flt["name"] or "wheelset" in nom["name"]:
            assert rel < 0.01, (nom["name"], nom["damping_ratio"], flt["damping_ratio"])
        if rel > 0.02:
            changed.append(flt["name"])
            # less damping, never more
            assert flt["damping_ratio"] < nom["damping_ratio"]
    # the damper acts vertically at the leading bogie's front-left corner: bounce, pitch, roll
    assert any("bogie pitch (bogie 1)" in n for n in changed), changed
    assert any("bogie roll (bogie 1)" in n for n in changed), changed
    assert all("bogie" in n and "(bogie 1)" in n for n in changed), changed


def test_fault_reduces_c_of_the_named_element_only(coach):
    faulty = coach.with_damper_fractions({"2R": 0.5})
    diff = coach.C_ext - faulty.C_ext
    j = coach.element_rows["primary_damper_2R"]
    assert np.allclose(diff, 0.5 * 4e3 * np.outer(j, j))


def test_nominal_vehicle_stable_at_160_and_critical_speed(coach):
    assert max_real_part(coach, 160.0) < 0
    vc = critical_speed_kmh(coach)
    assert 160.0 < vc < 600.0
    assert max_real_part(coach, vc - 1.0) < 0 < max_real_part(coach, vc + 1.0)


def test_fault_vector_reaches_its_damper_and_bad_ones_are_refused(coach):
    faulty = load_vehicle(faults={"4R": 0.1})
    assert faulty.damper_fractions[DAMPERS.index("4R")] == 0.1
    j = coach.element_rows["primary_damper_4R"]
    assert np.allclose(coach.C_ext - faulty.C_ext, 0.9 * 4e3 * np.outer(j, j))
    with pytest.raises(ValueError, match="unknown damper '5L'"):
        coach.with_damper_fractions({"5L": 0.5})
    with pytest.raises(ValueError, match=r"fraction of 4R = -0.1 is outside"):
        coach.with_damper_fractions([1.0] * 7 + [-0.1])
    with pytest.raises(ValueError, match="3 damping fractions given; expected 8"):
        load_vehicle(faults=[1.0] * 3)
    with pytest.raises(ValueError, match="speed_kmh"):
        load_vehicle().linearised(0.0)


# -- real-profile contact (vehicle=manchester_coach_profile) ---------------------------------


@pytest.fixture(scope="module")
def profile_coach() -> CoachModel:
    return CoachModel.from_config(compose_config("vehicle=manchester_coach_profile").vehicle)


def test_profile_vehicle_states_only_the_contact_and_composes_like_hydra(coach, profile_coach):
    from damperml.sim.vehicle import vehicle_config

    base, prof = vehicle_config("manchester_coach"), vehicle_config("manchester_coach_profile")
    assert {k for k in prof if prof[k] != base.get(k)} == {"name", "contact"}
    assert prof == profile_coach.params  # the same tree as Hydra's composition
    assert profile_coach.contact_model == "profile" and coach.contact_model == "linear"
    assert np.array_equal(profile_coach.M, coach.M) and np.array_equal(profile_coach.K, coach.K)


def test_profile_linearisation_is_the_en15302_conicity(coach, profile_coach):
    """The linear part about the centred wheelset: EN 15302's regression at 3 mm (0.185,
    docs/contact.md), Kalker's coefficients of the centred tread patch; with the same values
    the linear model gives the same eigenvalues."""
    from damperml.sim.contact_geometry import equivalent_conicity

    pc = profile_coach.profile_contact
    assert profile_coach.conicity == pytest.approx(
        float(equivalent_conicity(pc.table, [0.003])[0]), rel=1e-12)
    assert profile_coach.conicity == pytest.approx(0.185, abs=0.001)
    # creep coefficients: Hertz's ellipse of the centred tread at the static load, Kalker's C
    from damperml.sim.contact_geometry import PATCH_FIELDS
    from damperml.sim.fastsim import kalker_coefficients as kalker_c
    from damperml.sim.hertz import hertz_ellipse

    row = pc.table.patches[int(np.argmin(np.abs(pc.table.y_m))), 0, 0]
    f = {k: float(row[PATCH_FIELDS.index(k)]) for k in PATCH_FIELDS}
    n = profile_coach.static_wheel_load_N / np.cos(f["contact_angle_rad"])
    a, b, _, _ = hertz_ellipse(f["curvature_x_per_m"], f["curvature_y_per_m"], n, 82e9, 0.28)
    c11, c22, _ = kalker_c(a / b, 0.28)
    assert profile_coach.f11 == pytest.approx(82e9 * a * b * c11, rel=1e-6)
    assert profile_coach.f22 == pytest.approx(82e9 * a * b * c22, rel=1e-6)
    params = {**coach.params, "contact": {**coach.params["contact"],
                                          "conicity": profile_coach.conicity}}
    twin = CoachModel(params)
    twin.f11, twin.f22, twin.K_gy = profile_coach.f11, profile_coach.f22, profile_coach.K_gy
    for v in (60.0, 160.0, 250.0):
        a = np.sort_complex(profile_coach.linearised(v).eigenvalues())
        b = np.sort_complex(twin.linearised(v).eigenvalues())
        assert np.allclose(a, b, rtol=1e-9, atol=1e-9)
    assert 160.0 < critical_speed_kmh(profile_coach) < 600.0


def test_profile_contact_config_errors():
    base = CoachModel.from_config(compose_config().vehicle).params
    bad = {**base, "contact": {**base["contact"], "model": "profile"}}
    with pytest.raises(ValueError, match="needs contact"):
        CoachModel(bad)
    bad["contact"].update({"profiles": "s1002_uic60", "rail_lateral_stiffness_N_m": -1.0,
                           "linearisation_amplitude_m": 0.003, "table_y_max_m": 0.012,
                           "table_step_m": 1e-4, "creep_table_nodes": 33,
                           "fastsim_grid": [20, 20]})
    with pytest.raises(ValueError, match="rail_lateral_stiffness_N_m"):
        CoachModel(bad)
