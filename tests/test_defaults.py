"""One source per default: tasks/_defaults.yaml. The dataclasses that mirror config sections
take their defaults from it, so changing the YAML changes them (and nothing else holds a copy)."""

from __future__ import annotations

import copy
import dataclasses

import pytest

from ens3_mj import defaults
from ens3_mj.config import RobotSpec, compose, to_dict
from ens3_mj.ens3.algorithm import ENS3Config
from ens3_mj.ens3.variation import VariationParams
from ens3_mj.sensors import MEASURED_IR_DEFAULTS, NoiseLevels


def test_dataclass_defaults_are_the_yaml_defaults():
    yaml = defaults._tree()
    robot = RobotSpec()
    for key in ("control_period", "physics_timestep", "max_speed", "quantize_speed",
                "latency_steps", "ir_model"):
        assert getattr(robot, key) == yaml["robot"][key], key
    assert robot.noise == yaml["robot"]["noise"]
    levels = NoiseLevels()
    assert (levels.proximity, levels.proximity_floor, levels.light) == tuple(
        yaml["robot"]["noise"][k] for k in ("proximity", "proximity_floor", "light"))
    assert MEASURED_IR_DEFAULTS == yaml["robot"]["ir"]
    assert VariationParams().to_dict() == yaml["variation"]
    cfg = ENS3Config()
    assert (cfg.population, cfg.pressure, cfg.selection) == (
        yaml["population"], yaml["selection"]["pressure"], yaml["selection"]["method"])
    assert (cfg.neuron_cost, cfg.synapse_cost) == (yaml["costs"]["neuron"],
                                                   yaml["costs"]["synapse"])


def test_a_task_without_overrides_gets_the_dataclass_defaults():
    c = to_dict(compose("obstacle"))
    assert VariationParams.from_mapping(c["variation"]) == VariationParams()
    assert RobotSpec(**{k: v for k, v in c["robot"].items() if k != "ir"}) == RobotSpec()


def test_changing_the_yaml_changes_every_default(monkeypatch):
    changed = copy.deepcopy(defaults._tree())
    changed["robot"]["noise"]["motor"] = 0.25
    changed["robot"]["noise"]["light"] = 0.2
    changed["robot"]["physics_timestep"] = 0.01
    changed["variation"]["p_insert_neuron"] = 0.5
    changed["population"] = 12
    monkeypatch.setattr(defaults, "_tree", lambda: changed)
    assert RobotSpec().noise["motor"] == 0.25 and RobotSpec().physics_timestep == 0.01
    assert RobotSpec(noise={"proximity": 0.1}).noise_level("motor") == 0.25
    assert VariationParams().p_insert_neuron == 0.5
    assert NoiseLevels().light == 0.2
    assert ENS3Config().population == 12


def test_unknown_default_key_is_refused():
    with pytest.raises(KeyError, match="robot.nois"):
        defaults.default("robot.nois.motor")
    assert dataclasses.is_dataclass(RobotSpec)
