"""The vehicle's topology as data: sensors and suspension components added through config alone.

A sensor is an entry of ``vehicle.sensors`` and a fault on any spring or damper a scenario's
``faults`` entry; neither needs a line of Python. The facts checked are physical: a rigid body's
vertical acceleration is linear along it, the rigid track prescribes the axleboxes, a weakened
spring is a rank-one change of the stiffness matrix.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import compose_config

from damperml.apps.simulate import simulate_campaign
from damperml.channels import CHANNELS, SensorLayout
from damperml.components import COMPONENTS, PRIMARY_DAMPERS, component_name
from damperml.ml.features import build_dataset
from damperml.ml.datasets import load_dataset
from damperml.runs import read_run
from damperml.scenarios import ComponentFaults, DamperFractions
from damperml.sim.vehicle import load_vehicle

CENTRE_SENSOR = ("+vehicle.sensors.carbody_c_z={body:carbody,point_m:[0.0,0.0,1.2],axis:z,"
                 "tags:{kind:carbody,position:centre}}")
SPRING_FAULT = "+scenarios.Sp1={category:0,faults:{primary.k_vertical.1L:0.7}}"


def _campaign(root, *overrides):
    return compose_config("simulate.s_start_m=200", "simulate.s_end_m=320",
                          "simulate.speeds_kmh=[100]", "simulate.n_jobs=1", *overrides,
                          root=root)


def test_every_element_of_the_coach_is_addressable_and_names_are_checked():
    coach = load_vehicle()
    named = {e.stiffness_component for e in coach.elements} | {
        e.damping_component for e in coach.elements}
    assert named - {""} == set(COMPONENTS)  # every name reaches an element, and back
    assert component_name("2R") == "primary.c_vertical.2R" == PRIMARY_DAMPERS[3]
    with pytest.raises(ValueError, match="did you mean primary.k_vertical.1L"):
        component_name("primary.k_vertcal.1L")
    with pytest.raises(ValueError, match="named twice"):
        ComponentFaults({"1L": 0.5, "primary.c_vertical.1L": 0.5})
    with pytest.raises(ValueError, match=r"stiffness fraction of primary.k_vertical.1L = 2.0"):
        ComponentFaults({"primary.k_vertical.1L": 2.0})
    # the study's view is unchanged: the eight dampers, by corner
    faults = ComponentFaults({"1L": 0.1, "secondary.c_lateral.bogie2": 0.5})
    assert faults.damper_fractions == DamperFractions({"1L": 0.1})
    assert faults.others == {"secondary.c_lateral.bogie2": 0.5}


@pytest.mark.parametrize("component, element, prop", [
    ("primary.k_vertical.1L", "primary_vert_spring_1L", "stiffness"),
    ("secondary.c_vertical.bogie2.right", "secondary_vert_2R", "damping"),
    ("secondary.c_lateral.bogie1", "secondary_lat_damper_1", "damping"),
])
def test_a_weakened_component_is_a_rank_one_change_of_its_element_only(component, element, prop):
    """K (or C) changes by (f - 1) k j j' with j the element's Jacobian row: nothing else."""
    nominal, faulty = load_vehicle(), load_vehicle(faults={component: 0.7})
    e = next(e for e in nominal.elements if e.name == element)
    j = nominal.element_rows[element]
    value = getattr(e, prop)
    K0, K1 = (nominal.K_ext, faulty.K_ext) if prop == "stiffness" else (nominal.C_ext, faulty.C_ext)
    np.testing.assert_allclose(K1 - K0, -0.3 * value * np.outer(j, j), atol=1e-9 * np.abs(K0).max())
    other = nominal.C_ext if prop == "stiffness" else nominal.K_ext
    assert np.array_equal(other, faulty.C_ext if prop == "stiffness" else faulty.K_ext)


def test_a_sensor_added_through_config_alone_is_simulated_recorded_and_featured(tmp_path):
    """A carbody accelerometer above the body's centre: no Python edited. The carbody is rigid,
    so at the centre its vertical acceleration is the mean of the two points above the bogie
    centres (same height, +-a_bogie); the other 36 channels are those of the standard run."""
    standard = read_run(simulate_campaign(_campaign(tmp_path / "a", "simulate.scenarios=[Sc4]"))[0])
    cfg = _campaign(tmp_path / "b", "simulate.scenarios=[Sc4,Sc1]", CENTRE_SENSOR)
    path, other = simulate_campaign(cfg)
    run = read_run(path)
    assert run.channels == (*CHANNELS, "carbody_c_z") and run.acc.shape[1] == 37
    assert run.layout.one(position="centre") == 36  # the layout travels with the file
    assert run.layout == SensorLayout.from_config(compose_config(CENTRE_SENSOR).vehicle.sensors)
    assert np.array_equal(run.acc[:, :36], standard.acc)
    mean = 0.5 * (run.acc[:, CHANNELS.index("carbody_1_z")] + run.acc[:, CHANNELS.index("carbody_2_z")])
    np.testing.assert_allclose(run.acc[:, 36], mean, rtol=0, atol=1e-12 * np.abs(mean).max())
    # features: the PSD takes every sensor, the transmissibility finds its pairs by tag
    for kind, version, width in (("study", "p", 37), ("transmissibility", "t", 42)):
        feats = compose_config(f"features={kind}", "features.min_record_s=3.0").features
        ds = load_dataset(build_dataset([path], feats, version, tmp_path / "f").parent, version)
        assert ds.X.shape[2] == width
        if kind == "study":
            assert ds.channels[-1] == "carbody_c_z"
        else:
            base = load_dataset(build_dataset([standard.path], feats, "t0", tmp_path / "g").parent,
                                "t0")
            assert np.array_equal(ds.X, base.X)
    # a dataset holds one layout: mixing the two is refused with the runs named
    feats = compose_config("features=study").features
    with pytest.raises(ValueError, match="another sensor layout"):
        build_dataset([standard.path, other], feats, "mixed", tmp_path / "h")


def test_a_primary_spring_fault_through_config_alone(tmp_path):
    """``faults: {primary.k_vertical.1L: 0.7}`` in a scenario: the rigid track prescribes every
    axlebox's vertical motion, so those channels are the nominal run's bit for bit, while the
    frame above the weak spring moves more (it is held by a softer spring; same damper)."""
    cfg = _campaign(tmp_path, SPRING_FAULT, "simulate.scenarios=[Sc1,Sp1]")
    paths = simulate_campaign(cfg)
    nominal, spring = (read_run(p) for p in paths)
    assert spring.meta["component_faults"] == {"primary.k_vertical.1L": 0.7}
    assert spring.meta["damper_fractions"] == nominal.meta["damper_fractions"]
    assert spring.meta["input_hash"] != nominal.meta["input_hash"]
    axlebox_z = list(spring.layout.select(kind="axlebox", axis="z"))
    assert np.array_equal(spring.acc[:, axlebox_z], nominal.acc[:, axlebox_z])
    frame = spring.layout.one(kind="frame", corner="1L", axis="z")
    far = spring.layout.one(kind="frame", corner="4R", axis="z")
    change = lambda c: np.std(spring.acc[:, c] - nominal.acc[:, c]) / np.std(nominal.acc[:, c])
    assert change(frame) > 0.02 and change(frame) > 20 * change(far)
