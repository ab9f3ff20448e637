"""Wheel-rail contact law: Kalker coefficients, saturation, creepages, flange."""

import numpy as np
import pytest

from damperml.sim.contact import (
    ContactParameters,
    LinearContactLaw,
    gravitational_stiffness,
    kalker_coefficients,
    shen_hedrick_elkins,
    wheelset_contact,
)

P = ContactParameters()
ARGS = {"speed_m_s": 44.4, "f11": 9.7e6, "f22": 8.8e6, "lam": 0.2, "r0": 0.46, "b0": 0.75,
        "mu": 0.3, "clearance": 0.008, "k_flange": 18.23e6, "c_flange": 0.0, "blend": 1e-3}


def call(y=0.0, vy=0.0, psi=0.0, dpsi=0.0, kappa=0.0, ql=54.5e3, qr=54.5e3):
    a = ARGS
    law = LinearContactLaw(a["speed_m_s"], a["f11"], a["f22"], a["lam"], a["r0"], a["b0"],
                           a["mu"], a["clearance"], a["k_flange"], a["c_flange"], a["blend"])
    return wheelset_contact(y, vy, psi, dpsi, kappa, ql, qr, law)


def test_kalker_coefficients_at_static_load_and_hertz_scaling():
    f11, f22, f23 = kalker_coefficients(P, 54.5e3)
    # G a b C: 82e9 * 5.9e-3 * 4.4e-3 * C11 (reference note)
    assert f11 == pytest.approx(82e9 * 5.9e-3 * 4.4e-3 * 4.55, rel=1e-12)
    assert f22 == pytest.approx(82e9 * 5.9e-3 * 4.4e-3 * 4.14, rel=1e-12)
    assert f23 == pytest.approx(20.2e3, rel=0.01)
    g11, _, g23 = kalker_coefficients(P, 8 * 54.5e3)  # a, b ~ Q^(1/3): ab ~ Q^(2/3)
    assert g11 / f11 == pytest.approx(4.0, rel=1e-12)
    assert g23 / f23 == pytest.approx(8.0, rel=1e-12)
    with pytest.raises(ValueError, match="wheel_load_N"):
        kalker_coefficients(P, -1.0)


def test_shen_hedrick_elkins_limits():
    beta = np.linspace(0, 10, 2001)
    force = beta * shen_hedrick_elkins(beta)  # in units of mu Q
    assert force[0] == 0 and np.all(np.diff(force) >= -1e-12)  # monotonic
    assert np.all(force <= 1 + 1e-12)  # never above the friction limit
    assert force[beta >= 3].min() == pytest.approx(1.0)  # fully saturated
    small = 1e-4
    assert small * shen_hedrick_elkins(small) == pytest.approx(small, rel=1e-3)  # slope 1


def test_pure_rolling_offset_cancels_longitudinal_creep():
    kappa = 1 / 600
    y0 = -ARGS["r0"] * ARGS["b0"] * kappa / ARGS["lam"]  # outward = to the right in a left curve
    res = call(y=y0, kappa=kappa)
    assert abs(res[0]) < 1e-15 and abs(res[1]) < 1e-15
    # and a centred wheelset in the curve gets xi_x(L) = -b0 kappa (inner wheel)
    assert call(kappa=kappa)[0] == pytest.approx(-ARGS["b0"] * kappa)


def test_linear_range_and_saturation_of_creep_forces():
    res = call(psi=1e-6)  # tiny attack angle: linear
    assert res[5] == pytest.approx(ARGS["f22"] * 1e-6, rel=1e-3)  # SHE: 1 - beta/3
    res = call(psi=0.02)  # large: saturated at mu Q on each wheel
    assert np.hypot(res[3], res[5]) == pytest.approx(0.3 * 54.5e3, rel=1e-9)
    assert res[5] > 0
    # an unloaded wheel carries no creep force
    res = call(psi=1e-3, ql=-10.0)
    assert res[3] == 0 and res[5] == 0


def test_flange_dead_band():
    clear, k, w = ARGS["clearance"], ARGS["k_flange"], ARGS["blend"]
    assert call(y=clear - w)[9] == 0 and call(y=-(clear - w))[10] == 0  # free inside the play
    fl = call(y=0.010)
    assert fl[9] == pytest.approx(-k * (0.010 - clear)) and fl[10] == 0  # linear spring beyond
    fr = call(y=-0.010)
    assert fr[10] == pytest.approx(k * (0.010 - clear)) and fr[9] == 0
    # the blend is C1: force and slope continuous at both ends, force monotonic
    y = np.linspace(clear - 2 * w, clear + 2 * w, 4001)
    f = np.array([-call(y=v)[9] for v in y])
    assert np.all(np.diff(f) >= 0)
    slope = np.diff(f) / np.diff(y)
    assert np.abs(np.diff(slope)).max() < 0.01 * k  # no jump in stiffness
    assert slope[-1] == pytest.approx(k, rel=1e-3)


def test_gravitational_stiffness():
    kgy, kgpsi = gravitational_stiffness(109e3, 0.2, 0.75)
    assert kgy == pytest.approx(109e3 * 0.2 / 0.75) and kgpsi == pytest.approx(-109e3 * 0.2 * 0.75)


def test_bad_contact_config():
    with pytest.raises(ValueError, match="conicity"):
        ContactParameters(conicity=0.0)
    with pytest.raises(ValueError, match=r"contact: unknown key\(s\) \['conicty'\]"):
        ContactParameters.from_config({"conicty": 0.2})


# -- real-profile contact (contact.model: profile) -----------------------------------------------

from damperml.sim.contact import (  # noqa: E402  (the profile half of the module)
    CREEP_TABLE_AB,
    CREEP_TABLE_T_MAX,
    PROFILE_PARAMS,
    contact_input_digest,
    creep_table_lookup,
    normalised_creep_table,
    profile_wheelset_contact,
)
from damperml.sim.fastsim import fastsim_kernel  # noqa: E402
from damperml.sim.fastsim import kalker_coefficients as kalker_c  # noqa: E402

AB0 = np.log(CREEP_TABLE_AB[0])
DAB = np.log(CREEP_TABLE_AB[1]) - AB0


@pytest.fixture(scope="module")
def creep_table():
    return normalised_creep_table(33)


@pytest.fixture(scope="module")
def profile_coach():
    from damperml.sim.vehicle import load_vehicle

    return load_vehicle("manchester_coach_profile")


def _table_force(tab, xi, eta, phi, a, b, n, mu=0.3, g=82e9):
    c11, c22, c23 = kalker_c(a / b, 0.28)
    sc = g * a * b / (mu * n)
    fx, fy = creep_table_lookup(sc * c11 * xi, sc * c22 * eta, sc * np.sqrt(a * b) * c23 * phi,
                                np.log(a / b), tab, CREEP_TABLE_T_MAX, AB0, DAB)
    return mu * n * fx, mu * n * fy


def test_creep_table_no_creepage_no_force_and_dissipates(creep_table):
    assert _table_force(creep_table, 0.0, 0.0, 0.0, 6e-3, 4e-3, 5e4) == (0.0, 0.0)
    rng = np.random.default_rng(0)
    for _ in range(500):  # without spin the creep force never feeds energy in: F . xi <= 0
        xi, eta = rng.normal(0, 3e-3, 2)
        fx, fy = _table_force(creep_table, xi, eta, 0.0, 6e-3, rng.uniform(2e-3, 8e-3), 5e4)
        assert fx * xi + fy * eta <= 1e-9
        assert np.hypot(fx, fy) <= 0.3 * 5e4 * (1 + 1e-9)  # never above mu N


def test_creep_table_follows_fastsim_linear_theory_and_saturation(creep_table):
    a, b, n = 6e-3, 4.5e-3, 5e4
    c11, c22, c23 = kalker_c(a / b, 0.28)
    g = 82e9
    # small creepage: Kalker's linear theory (FASTSIM's flexibilities are chosen so)
    fx, fy = _table_force(creep_table, 1e-6, 2e-6, 0.0, a, b, n)
    assert fx == pytest.approx(-g * a * b * c11 * 1e-6, rel=0.01)
    assert fy == pytest.approx(-g * a * b * c22 * 2e-6, rel=0.01)
    # full slip: mu N against the creepage
    fx, fy = _table_force(creep_table, 0.05, 0.0, 0.0, a, b, n)
    assert -fx / (0.3 * n) == pytest.approx(1.0, abs=0.005) and abs(fy) < 1e-6 * n
    # against FASTSIM itself (20 x 20) on tread- and flange-like patches, spin included
    rng = np.random.default_rng(1)
    for flange in (False, True):
        errs = []
        for _ in range(300):
            nn = rng.uniform(10e3, 100e3)
            ratio = rng.uniform(0.3, 0.6) if flange else rng.uniform(0.4, 2.5)
            bb = 4.5e-3 * (nn / 54e3) ** (1 / 3) / np.sqrt(ratio)
            aa = ratio * bb
            xi = rng.normal(0, 0.03 if flange else 2e-3)
            eta = rng.normal(0, 5e-3 if flange else 2e-3)
            phi = rng.uniform(1.5, 2.2) * rng.choice([-1, 1]) if flange else rng.normal(0, 0.2)
            c = kalker_c(aa / bb, 0.28)
            ref = fastsim_kernel(xi, eta, phi, aa, bb, nn, 0.3, g, *c, 20, 20, True)[:2]
            got = _table_force(creep_table, xi, eta, phi, aa, bb, nn)
            errs.append(np.hypot(got[0] - ref[0], got[1] - ref[1]) / (0.3 * nn))
        # docs/vehicle.md: tread mean 0.2 %, 95th 0.7 %; flange mean 1.8 %, 95th 3.9 % of mu N
        limit = (0.025, 0.05) if flange else (0.005, 0.015)
        assert np.mean(errs) < limit[0] and np.percentile(errs, 95) < limit[1], (flange, errs)


def _profile_call(coach, y=0.0, vy=0.0, psi=0.0, dpsi=0.0, kappa=0.0, ql=None, qr=None):
    from damperml.sim.simulation import _contact_law

    q0 = coach.static_wheel_load_N
    law = _contact_law(coach, 40.0)
    out = np.zeros((1, 2, 8))
    fy, mz = profile_wheelset_contact(y, vy, psi, dpsi, kappa, q0 if ql is None else ql,
                                      q0 if qr is None else qr, law, out, 0,
                                      np.zeros((2, 2, 12)), np.zeros((2, 4)))
    return fy, mz, out[0]


def test_profile_contact_centred_wheelset_has_no_net_force(profile_coach):
    assert len(_profile_call(profile_coach)[2]) == 2 and len(PROFILE_PARAMS) == 16
    fy, mz, out = _profile_call(profile_coach)
    assert abs(fy) < 1e-6 and abs(mz) < 1e-6
    assert np.abs(out[:, 0]).max() < 1e-9     # no longitudinal creepage, no F_x
    assert out[0, 2] < 0 < out[1, 2]          # each tread pushes its wheel towards the centre
    assert np.all(out[:, 7] == 0.0)           # flanges free


def test_profile_contact_restores_and_loads_the_flange(profile_coach):
    q0 = profile_coach.static_wheel_load_N
    # a shifted wheelset is pushed back (gravitational + spin), more so as it approaches the flange
    forces = [_profile_call(profile_coach, y=y)[0] for y in (1e-3, 3e-3, 5.5e-3, 7e-3, 9e-3)]
    assert all(f < 0 for f in forces) and np.all(np.diff(forces) < 0), forces
    fy, _, out = _profile_call(profile_coach, y=9e-3)
    # flange patch carries load; lateral on the rail: k_rail * deflection, below Q tan(70 deg)
    assert out[0, 7] > 0 and out[1, 7] == 0
    assert 0 < -out[0, 3] < q0 * np.tan(np.radians(70)) * 1.05
    # the vertical load is shared: sum over patches of N cos(delta) = Q (checked on the table)
    pc = profile_coach.profile_contact
    i = int(np.argmin(np.abs(pc.table.y_m - 4.8e-3)))
    from damperml.sim.contact import _share_load

    rows = pc.patches[i, 0]
    nrm = np.zeros((1, 4))
    _share_load(rows[None], 0, q0, nrm)
    assert nrm[0, :2].min() > 0  # two-point contact: tread and flange root
    assert nrm[0, :2] @ rows[:, 1] == pytest.approx(q0, rel=1e-9)  # column 1: cos(delta)
    # the cube roots Hertz's semi-axes scale with, shared and single-patch
    np.testing.assert_allclose(nrm[0, 2:] ** 3, nrm[0, :2], rtol=1e-12)
    i0 = int(np.argmin(np.abs(pc.table.y_m)))
    _share_load(pc.patches[i0, 0][None], 0, q0, nrm)
    assert nrm[0, 1] == 0.0 and nrm[0, 3] == 0.0  # the centred tread bears alone
    assert nrm[0, 0] == pytest.approx(q0 / pc.patches[i0, 0, 0, 1], rel=1e-12)
    assert nrm[0, 2] ** 3 == pytest.approx(nrm[0, 0], rel=1e-12)


def test_rail_deflection_balances_the_flange_force(profile_coach):
    pc = profile_coach.profile_contact
    k = 18.23e6
    half = (pc.rail_shift.shape[1] - 1) // 2
    y = pc.table.step_m * np.arange(-half, half + 1)
    j = 5  # 50 kN
    shift = pc.rail_shift[0, :, j]
    assert np.all(shift[np.abs(y) < 4e-3] == 0.0)   # tread contact: rigid rail
    assert np.allclose(pc.rail_shift[1, ::-1, j], -shift)  # mirror symmetric
    assert np.all(shift <= 0.0) and np.all(np.diff(y + shift) >= -1e-12)  # rail yields outwards
    from damperml.sim.contact import _flange_push

    # beyond the flank's capacity (50 kN tan(70 deg) = 137 kN = k * 7.5 mm) the wheel climbs:
    # at 15 mm it is at the table's end (12 mm)
    i15 = int(np.argmin(np.abs(y - 15e-3)))
    assert y[i15] + shift[i15] == pytest.approx(pc.table.y_m[-1])
    for y_r in (6e-3, 9e-3, 12e-3):
        i = int(np.argmin(np.abs(y - y_r)))
        y_c = y[i] + shift[i]
        push = np.zeros(1)
        _flange_push(pc.patches, 0, np.array([y_c]), 50e3, pc.table.y0_m, pc.table.step_m, push)
        assert k * (-shift[i]) == pytest.approx(push[0], rel=0.02, abs=50.0)
        assert push[0] <= 50e3 * np.tan(1.25)  # at most Q tan(delta_max): then the wheel climbs


def test_contact_digest_covers_the_profile_file_bytes(tmp_path):
    from damperml.io import PROJECT_ROOT, load_config_group

    assert contact_input_digest({"contact": {"conicity": 0.2}}) is None
    pair = load_config_group("profiles", "s1002_uic60")
    cfg = {"contact": {"model": "profile", "profiles": pair}}
    d0 = contact_input_digest(cfg)
    wheel = tmp_path / "wheel.prw"
    wheel.write_bytes((PROJECT_ROOT / pair["wheel_file"]).read_bytes())
    same = {"contact": {"model": "profile", "profiles": {**pair, "wheel_file": str(wheel)}}}
    d1 = contact_input_digest(same)
    assert d0 is not None and d1 != d0               # the path is part of the config
    wheel.write_bytes(wheel.read_bytes() + b"\n")    # same name, one byte more
    assert contact_input_digest(same) != d1
    with pytest.raises(ValueError, match="profiles"):
        contact_input_digest({"contact": {"model": "profile"}})


def test_bad_profile_contact_config():
    base = {"conicity": 0.2}
    with pytest.raises(ValueError, match="contact.model"):
        ContactParameters.from_config({**base, "model": "exact"})
    with pytest.raises(ValueError, match="needs contact"):
        ContactParameters.from_config({**base, "model": "profile"})
    with pytest.raises(ValueError, match="creep_table_nodes"):
        normalised_creep_table(28)


def test_run_input_hash_follows_the_profile_files(tmp_path, monkeypatch):
    """damperml-simulate's run hash takes the profile files' digest (not only their names):
    another digest with the same config gives another hash; the linear default has none."""
    from conftest import compose_config

    import damperml.apps.simulate as app

    over = ("simulate.seeds=[0]", "simulate.scenarios=[Sc1]", "simulate.speeds_kmh=[100]")
    cfg = compose_config("vehicle=manchester_coach_profile", *over, root=tmp_path)
    h0 = app.plan_runs(cfg)[0][0].input_hash
    monkeypatch.setattr(app, "contact_input_digest", lambda vehicle: "0" * 64)
    assert app.plan_runs(cfg)[0][0].input_hash != h0
    linear = compose_config(*over, root=tmp_path)
    calls = []
    monkeypatch.setattr(app, "contact_input_digest", lambda vehicle: calls.append(1))
    app.plan_runs(linear)
    assert calls == [1]  # asked, answered None: the default's hash has no digest key
