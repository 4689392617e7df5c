"""The one source of every config default: tasks/_defaults.yaml.

Every task config is composed on top of that file, so its values are what a run uses; the
Python dataclasses that mirror config sections (RobotSpec, VariationParams, ENS3Config) and the
measured IR model take their defaults from here instead of writing the numbers again, so a
default changed in the YAML changes everywhere (tests/test_defaults.py holds them to it).
"""

from __future__ import annotations

import copy
from functools import lru_cache
from typing import Any

from .paths import tasks_dir


@lru_cache(maxsize=1)
def _tree() -> dict[str, Any]:
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.load(tasks_dir() / "_defaults.yaml"), resolve=True)


def default(key: str) -> Any:
    """The default of the dotted config key `key` (e.g. `robot.noise.motor`), a fresh copy."""
    node: Any = _tree()
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(f"tasks/_defaults.yaml has no key {key!r}")
        node = node[part]
    return copy.deepcopy(node)


def section(key: str) -> dict[str, Any]:
    """A whole section of the defaults (e.g. `variation`), a fresh copy."""
    value = default(key)
    if not isinstance(value, dict):
        raise KeyError(f"tasks/_defaults.yaml key {key!r} is not a section")
    return value
