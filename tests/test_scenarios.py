"""Scenarios of Tab. 5/6 and the channel order, as composed from the real config."""

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from damperml.channels import CHANNELS, WHEELS, channel_names
from damperml.scenarios import DAMPERS, Scenario, scenarios_from_config

CONF = str(Path(__file__).resolve().parents[1] / "conf")


@pytest.fixture(scope="module")
def study():
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("config", overrides=["paths.root_dir=/tmp"])
    return scenarios_from_config(OmegaConf.to_container(cfg.scenarios, resolve=True))


def test_channels_are_36_unique_in_documented_groups():
    assert len(CHANNELS) == 36 == len(set(CHANNELS))
    assert channel_names() == CHANNELS
    assert sum(c.startswith("axlebox_") for c in CHANNELS) == 16
    assert sum(c.startswith("frame_") for c in CHANNELS) == 16
    assert sum(c.startswith("carbody_") for c in CHANNELS) == 4
    assert CHANNELS[:2] == ("axlebox_1L_z", "axlebox_1L_y")


def test_study_scenarios_match_tab5_and_tab6(study):
    assert list(study) == [f"Sc{i}" for i in range(1, 9)]
    # Tab. 6 categories
    assert [s.category for s in study.values()] == [0, 0, 1, 2, 0, 1, 3, 4]
    # Tab. 5 fault vectors (order 1L, 1R, 2L, 2R, 3L, 3R, 4L, 4R)
    assert study["Sc1"].fractions() == (1.0,) * 8
    assert study["Sc4"].fractions() == (0.1,) + (1.0,) * 7
    assert study["Sc7"].fractions() == (0.1, 0.1) + (1.0,) * 6
    assert study["Sc8"].fractions() == (0.5, 0.75, 0.5, 0.1, 0.75, 0.5, 0.1, 0.1)
    assert DAMPERS == WHEELS


def test_bad_scenarios_name_the_parameter():
    with pytest.raises(ValueError, match="unknown damper '5L'"):
        Scenario("X", {"5L": 0.5}, 1)
    with pytest.raises(ValueError, match=r"1L = 1.7 is outside \[0.0, 1.5\]"):
        Scenario("X", {"1L": 1.7}, 1)
    with pytest.raises(ValueError, match="category = 7"):
        Scenario("X", {}, 7)
