"""Unknown keys and bad values in the config groups are refused where they are read.

``+coach_observer.window=50`` used to be accepted and silently ignored (issue 10, section 5), and
so was a misspelt nested vehicle key (issue 20). Every group an app reads is checked when the
app starts (:func:`damperml.config_keys.check_groups`) against its schema in
:mod:`damperml.schema`; the error names the unknown key and the known ones, or the bad value
with its full key path. Every shipped config passes the same check.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from damperml import analysis
from damperml.apps import detect, evaluate, features, simulate, train
from damperml.apps.usage import APP_GROUPS
from damperml.config_keys import GROUP_KEYS, check_groups, check_keys
from damperml.diagnosis import rail_study
from damperml.io import CONF_DIR, compose_config
from damperml.schema import GROUPS, VEHICLE, ConfigError, validate
from damperml.sim.vehicle import CoachModel


def _plan(cfg):
    return simulate.plan_runs(cfg)


READERS = {
    # group override -> (extra overrides, what reads it)
    "simulate.sensor_nosie": ([], _plan),
    "irregularity.wavelength_min": ([], _plan),
    "track.radius_m": ([], _plan),
    "vehicle.damper": ([], _plan),
    "paths.raw": ([], features.build_features),
    "coach_observer.window": ([], detect.detect),
    "tracking.flush_every": ([], train.prepare),
    "recipe.learning_rate": ([], train.prepare),
    "scoring.costs": ([], evaluate.evaluate),
    "evaluate.model": ([], evaluate.evaluate),
    "observer.thresholds": (["+observer=default"],
                            lambda cfg: rail_study.run_from_config(cfg.observer)),
    "analysis.speed_kmh": (["+analysis=study"], analysis.study_settings),
}


@pytest.mark.parametrize("dotted", sorted(READERS))
def test_unknown_top_level_key_of_every_group_is_refused_by_its_reader(dotted, tmp_path):
    group, key = dotted.split(".")
    extra, reader = READERS[dotted]
    cfg = compose_config(f"paths.root_dir={tmp_path}", *extra, f"+{dotted}=50")
    with pytest.raises(ValueError) as info:
        reader(cfg)
    msg = str(info.value)
    assert msg.startswith(f"{group}: unknown key(s) ['{key}']; known: ["), msg
    known = re.search(r"known: (\[.*\])", msg).group(1)
    assert all(f"'{k}'" in known for k in GROUP_KEYS[group]), msg


@pytest.mark.parametrize("override, node, key", [
    ("simulate.sensor_noise={std: 0.05}", "simulate.sensor_noise", "std"),
    ("+coach_observer.mlflow.lg=false", "coach_observer.mlflow", "lg"),
    ("+scoring.cost.under=5", "scoring.cost", "under"),
    ("+recipe.optimiser.momentum=0.9", "recipe.optimiser", "momentum"),
])
def test_unknown_nested_key_is_named_with_its_node(override, node, key, tmp_path):
    cfg = compose_config(f"paths.root_dir={tmp_path}", override)
    group = node.split(".")[0]
    app = next(a for a, groups in APP_GROUPS.items() if group in groups)
    with pytest.raises(ValueError, match=re.escape(f"{node}: unknown key(s) ['{key}']; known: [")):
        check_groups(cfg, APP_GROUPS[app])


APPENDED = ("observer", "analysis", "robustness")
"""Groups conf/config.yaml does not list: composed with ``+group=option``."""


def _options() -> list[str]:
    out = []
    for group in sorted(GROUP_KEYS):
        plus = "+" if group in APPENDED else ""
        out += [f"{plus}{group}={p.stem}" for p in sorted((CONF_DIR / group).glob("*.yaml"))]
    out += [f"experiment={p.stem}" for p in sorted((CONF_DIR / "experiment").glob("*.yaml"))]
    return out


@pytest.mark.parametrize("option", _options())
def test_every_shipped_config_passes_the_check(option):
    """No false alarm: every option of every checked group, and every experiment, composes
    into a config whose groups hold only known keys, every key they must have and values the
    schemas accept."""
    cfg = compose_config(option)
    check_groups(cfg, GROUP_KEYS)


def test_every_group_has_one_schema_and_every_app_group_with_one_is_a_group_of_conf():
    assert GROUP_KEYS is GROUPS  # one home: config_keys keeps the name, schema holds them
    groups = {g for gs in APP_GROUPS.values() for g in gs}
    assert set(GROUP_KEYS) - {"observer", "analysis"} <= groups, "a schema no app checks"
    for group in GROUP_KEYS:
        assert Path(CONF_DIR / group).is_dir(), group


def test_check_keys_descends_only_into_mappings():
    schema = {"a": None, "b": ("x", "y"), "c": {"d": ("e",)}}
    check_keys({"a": {"anything": 1}, "b": None, "c": {"d": [1, 2]}}, schema, "g")
    check_keys({"b": {"x": 1}, "c": {"d": {"e": 2}}}, schema, "g")
    with pytest.raises(ValueError, match=re.escape("g.c.d: unknown key(s) ['f']; known: ['e']")):
        check_keys({"c": {"d": {"e": 1, "f": 2}}}, schema, "g")
    msg = "g: unknown key(s) ['z']; known: ['a', 'b', 'c']"
    with pytest.raises(ValueError, match=re.escape(msg)):
        check_keys({"a": 1, "z": 2}, schema, "g")


@pytest.mark.parametrize("override, message", [
    # Hydra reads an unbraced 1L:abc as the string "1L:abc"; braced, as {1L: "abc"}
    ("scenarios.Sc2.faults=1L:abc", "scenarios.Sc2.faults = '1L:abc': must be a mapping or null "
                                    "of suspension component (or corner: its primary "
                                    "damper) to fraction of nominal, e.g. faults={1L: 0.1}"),
    ("scenarios.Sc2.faults={1L:abc}",
     "scenario 'Sc2': damping fraction of 1L = 'abc' is not a number"),
    ("scenarios.Sc2=1L:abc", "scenario 'Sc2' = '1L:abc' is not a mapping"),
    ("+scenarios.Sc2.fault={1L:0.1}",
     "scenarios.Sc2: unknown key(s) ['fault']; known: ['faults'"),
    ("scenarios.Sc2.category=abc", "scenarios.Sc2.category = 'abc': must be an integer"),
    ("scenarios.Sc2.category=2.5", "scenarios.Sc2.category = 2.5: must be an integer"),
    ("scenarios.Sc2.category=7", "scenario 'Sc2': category = 7; expected one of [0, 1, 2, 3, 4]"),
])
def test_bad_scenario_value_names_the_scenario_key_and_value(override, message, tmp_path):
    cfg = compose_config(f"paths.root_dir={tmp_path}", override)
    with pytest.raises(ValueError, match=re.escape(message)):
        simulate.plan_runs(cfg)


def test_a_fraction_string_is_not_read_as_eight_characters():
    from damperml.scenarios import DamperFractions

    with pytest.raises(ValueError, match=re.escape("fault: '1L:abc' is neither a mapping")):
        DamperFractions("1L:abc", owner="fault")
    assert DamperFractions({"1L": 0.1})[0] == pytest.approx(0.1)


# -- the vehicle node (issue 20): every nested key checked like the rest ------------------------


VEHICLES = sorted(p.stem for p in (CONF_DIR / "vehicle").glob("*.yaml"))


@pytest.mark.parametrize("name", VEHICLES)
def test_every_conf_vehicle_passes_its_schema_composed_and_loaded(name):
    from damperml.io import to_plain
    from damperml.sim.vehicle import vehicle_config

    validate(compose_config(f"vehicle={name}").vehicle, VEHICLE, "vehicle")  # Hydra
    validate(vehicle_config(name), VEHICLE, "vehicle")                         # without Hydra
    assert set(to_plain(compose_config(f"vehicle={name}").vehicle)) == set(VEHICLE)


@pytest.mark.parametrize("override, message", [
    ("+vehicle.primary.k_vertcal_N_m=1.2e6",
     "vehicle.primary: unknown key(s) ['k_vertcal_N_m']; known: ['k_longitudinal_N_m'"),
    ("+vehicle.contact.conicty=0.2", "vehicle.contact: unknown key(s) ['conicty']; known: ["),
    ("+vehicle.geometry.wheel_radius=0.46", "vehicle.geometry: unknown key(s) ['wheel_radius']"),
    ("vehicle.mass.carbody_kg=-5.0", "vehicle.mass.carbody_kg = -5.0: must be > 0 [kg]"),
    ("vehicle.gravity_m_s2=0", "vehicle.gravity_m_s2 = 0: must be > 0 [m/s^2]"),
    ("vehicle.primary.c_vertical_Ns_m=abc",
     "vehicle.primary.c_vertical_Ns_m = 'abc': must be >= 0 [N s/m]"),
    ("vehicle.contact.poisson_ratio=0.5", "vehicle.contact.poisson_ratio = 0.5: must be in [0, 0.5) [-]"),
    ("+vehicle.contact.model=exact",
     "vehicle.contact.model = 'exact': must be one of ['linear', 'profile']"),
    ("+vehicle.contact.model=profile",
     "vehicle.contact.model = 'profile': needs contact.profiles, contact.rail_lateral_stiffness_N_m"),
    ("vehicle.bump_stop.force_N=[0,x]", "vehicle.bump_stop.force_N = [0, 'x']: must be a list of "
                                        "one or more values each a number [N]"),
])
def test_a_bad_vehicle_key_or_value_is_named_with_its_path(override, message, tmp_path):
    """Refused when the app starts (before any run) and by the coach itself."""
    from damperml.io import to_plain
    from damperml.sim.vehicle import CoachModel

    cfg = compose_config(f"paths.root_dir={tmp_path}", override)
    with pytest.raises(ConfigError, match=re.escape(message)):
        simulate.plan_runs(cfg)
    with pytest.raises(ConfigError, match=re.escape(message)):
        CoachModel(to_plain(cfg.vehicle))


def test_a_vehicle_without_a_key_the_code_reads_is_refused():
    from damperml.sim.vehicle import CoachModel, vehicle_config

    params = vehicle_config()
    del params["gravity_m_s2"]  # no code-side fallback any more: conf/ states it
    with pytest.raises(ConfigError, match=re.escape("vehicle: missing key(s) ['gravity_m_s2']")):
        CoachModel(params)
    params = vehicle_config()
    del params["inertia"]["bogie_yaw_kgm2"]
    with pytest.raises(ConfigError, match=re.escape(
            "vehicle.inertia: missing key(s) ['bogie_yaw_kgm2']")):
        CoachModel(params)


@pytest.mark.parametrize("override, message", [
    ("+vehicle.sensors.layout=[a, b]", "vehicle.sensors.layout = ['a', 'b']: must be a mapping"),
    ("+vehicle.sensors.c={body:carbody,point_m:[0.0,0.0],axis:z}",
     "vehicle.sensors.c.point_m = [0.0, 0.0]: must be a list of 3 values each a number [m]"),
    ("+vehicle.sensors.c={body:carbody,point_m:[0.0,0.0,1.2],axis:v}",
     "vehicle.sensors.c.axis = 'v': must be one of ['x', 'y', 'z']"),
    ("+vehicle.sensors.c={body:carbody,point_m:[0.0,0.0,1.2]}",
     "vehicle.sensors.c: missing key(s) ['axis']"),
    ("+vehicle.sensors.c={body:carbody,point:[0.0,0.0,1.2],axis:z}",
     "vehicle.sensors.c: unknown key(s) ['point']"),
])
def test_a_bad_sensor_is_refused_with_its_path(override, message):
    """vehicle.sensors is the sensor layout: each entry checked like every other key."""
    cfg = compose_config(override)
    with pytest.raises(ValueError, match=re.escape(message)):
        validate(cfg.vehicle, VEHICLE, "vehicle")
    with pytest.raises(ValueError, match=re.escape(message)):
        CoachModel.from_config(cfg.vehicle)


# -- constraints: one message format -------------------------------------------------------------


@pytest.mark.parametrize("override, message", [
    ("features.welch.overlap=1.0", "features.welch.overlap = 1.0: must be in [0, 1)"),
    ("features.bins.count=0", "features.bins.count = 0: must be an integer >= 1"),
    ("features.bins.count=9.5", "features.bins.count = 9.5: must be an integer >= 1"),
    ("features.kind=spectrogram",
     "features.kind = 'spectrogram': must be one of ['psd', 'log_psd', 'transmissibility']"),
    ("features.windows.length_m=-1", "features.windows.length_m = -1: must be > 0 or null [m]"),
    ("irregularity.spacing=random",
     "irregularity.spacing = 'random': must be one of ['log_jitter', 'log', 'uniform']"),
    ("irregularity.wavelength_min_m=0", "irregularity.wavelength_min_m = 0: must be > 0 [m]"),
    ("simulate.irregularity.wavelength_min_m=-1",
     "simulate.irregularity.wavelength_min_m = -1: must be > 0 or null [m]"),
    ("simulate.sensor_noise=0.05", "simulate.sensor_noise = 0.05: must be a mapping or null"),
    ("+split.test.speed_kmh_range=[100]",
     "split.test.speed_kmh_range = [100]: must be a list of 2 values each a number or null [km/h]"),
])
def test_a_bad_value_is_named_with_its_path_and_constraint(override, message, tmp_path):
    cfg = compose_config(f"paths.root_dir={tmp_path}", override)
    with pytest.raises(ConfigError, match=re.escape(message)):
        check_groups(cfg, GROUP_KEYS)


def test_constraints_read_like_sklearn_param_validation():
    from numbers import Integral, Real

    from damperml.schema import Array, Interval, Key, Node, Options

    assert str(Interval(Real, 0, None, closed="neither")) == "> 0"
    assert str(Interval(Real, 0, None, closed="left")) == ">= 0"
    assert str(Interval(Real, 0, 1, closed="both")) == "in [0, 1]"
    assert str(Interval(Integral, 1, None, closed="left")) == "an integer >= 1"
    for bad in (True, float("nan"), float("inf"), "1", None):
        assert not Interval(Real, 0, None, closed="neither").is_satisfied_by(bad), bad
    assert Options(str, ("a", "b")).is_satisfied_by("a")
    assert not Options(int, (0, 1)).is_satisfied_by(True)
    assert str(Array(str, length=2)) == "a list of 2 values each a string"
    node = Node({"k": Key(Interval(Real, 0, None, closed="neither"), unit="N/m"),
                 "o": Key(bool, optional=True)})
    validate({"k": 1.0}, node, "g")
    with pytest.raises(ConfigError, match=re.escape("g.k = -1: must be > 0 [N/m]")):
        validate({"k": -1}, node, "g")
    with pytest.raises(ConfigError, match=re.escape("g.o = 'yes': must be true or false")):
        validate({"k": 1.0, "o": "yes"}, node, "g")
    with pytest.raises(ConfigError, match=re.escape("g: missing key(s) ['k']")):
        validate({}, node, "g")
    assert issubclass(ConfigError, ValueError)  # what the apps and tests have always caught


def test_an_interpolation_only_its_app_resolves_is_left_to_its_reader():
    from omegaconf import OmegaConf

    from damperml.schema import Key, Node

    node = OmegaConf.create({"k": "${hydra:runtime.output_dir}", "m": "???"})
    validate(node, Node({"k": Key(str), "m": Key(str)}), "g")


def test_the_old_names_derive_from_the_schemas():
    from damperml import analysis, scenarios, schema
    from damperml.apps import robustness
    from damperml.ml.datasets import SPLIT_KEYS
    from damperml.ml.features import FeatureConfig
    from damperml.sim import contact, irregularity

    assert scenarios.SCENARIO_KEYS == tuple(schema.SCENARIO) == ("faults", "category",
                                                                 "description")
    assert irregularity.IRREGULARITY_KEYS == tuple(schema.IRREGULARITY_SYNTHESIS)
    assert SPLIT_KEYS == tuple(schema.SPLIT_SUBSET)
    assert FeatureConfig._KEYS == tuple(schema.FEATURES)
    assert robustness.ROBUSTNESS_KEYS is schema.ROBUSTNESS
    assert simulate.IRREGULARITY_SCHEMA is schema.IRREGULARITY
    assert contact.PROFILE_KEYS == schema.PROFILE_CONTACT_KEYS
    assert analysis.STUDY_SETTINGS["fault"] is None
    assert analysis.STUDY_SETTINGS["modes"] == {"speed_kmh"}
    # Options naming what the code implements are the implementing module's constant
    assert schema.CONTACT["model"].constraints[0].options == contact.CONTACT_MODELS


def test_the_schema_module_imports_nothing_of_the_package():
    """Every layer reads its schemas from it (tests/test_architecture.py: VOCABULARY), so it
    must not import them back; Options(ref=...) names a constant without importing it."""
    import ast

    from damperml import schema

    tree = ast.parse(Path(schema.__file__).read_text())
    imported = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    imported += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    assert not [m for m in imported if m and m.split(".")[0] == "damperml"], imported
