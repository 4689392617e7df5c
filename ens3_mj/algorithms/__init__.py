"""The algorithm registry: `algorithm: ens3 | neat | cmaes` in the task config.

    python -m ens3_mj.evolve task=obstacle                     # ENS3 (the default)
    python -m ens3_mj.evolve task=obstacle algorithm=neat      # neat-python 2.0.0
    python -m ens3_mj.evolve task=obstacle algorithm=cmaes     # cmaes 0.13.1, fixed network

Each entry builds an `Algorithm` (base.py) from the resolved config or from the JSON state in a
checkpoint. ENS3's settings are the top-level population / selection / costs / variation /
schedule keys (as before the registry existed); NEAT's are the `neat:` section and CMA-ES's the
`cmaes:` section, documented in tasks/_defaults.yaml and docs/algorithm.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..errors import UserError
from .base import Algorithm, AlgorithmEntry

__all__ = ["ALGORITHMS", "Algorithm", "AlgorithmEntry", "algorithm_name", "check_algorithm",
           "create_algorithm", "restore_algorithm"]


def _ens3_from_config(cfg: dict[str, Any], inputs: list[str], outputs: list[str]) -> Algorithm:
    from ..ens3.algorithm import ENS3

    return ENS3.from_config(cfg, inputs, outputs)


def _ens3_from_state(cfg: dict[str, Any], state: Mapping[str, Any]) -> Algorithm:
    from ..ens3.algorithm import ENS3, ens3_config

    ens3_config(cfg)  # the config is checked as at the start
    return ENS3.from_state_dict(state)


def _ens3_check(cfg: Mapping[str, Any]) -> None:
    from ..ens3.algorithm import ens3_config

    ens3_config(cfg)  # ENS3's own sections, even when another algorithm runs (the task
    # files carry them for every run, and resuming checks them again)


def _library(name: str) -> None:
    import importlib.util

    if importlib.util.find_spec(name) is None:
        raise UserError(f"algorithm={name} needs the {name} library, which is not "
                        "installed; install it with pip install -e '.[compare]'")


def _neat_check(cfg: Mapping[str, Any]) -> None:
    _library("neat")
    _ens3_check(cfg)
    from .neat_adapter import neat_config

    neat_config(cfg, 1, 2)


def _cmaes_check(cfg: Mapping[str, Any]) -> None:
    _library("cmaes")
    _ens3_check(cfg)
    from .cmaes_adapter import CMAESAlgorithm

    CMAESAlgorithm(cfg, ["x"], ["l", "r"], None, build=False)


def _neat_from_config(cfg: dict[str, Any], inputs: list[str], outputs: list[str]) -> Algorithm:
    from .neat_adapter import NEATAlgorithm

    return NEATAlgorithm.from_config(cfg, inputs, outputs)


def _neat_from_state(cfg: dict[str, Any], state: Mapping[str, Any]) -> Algorithm:
    from .neat_adapter import NEATAlgorithm

    return NEATAlgorithm.from_state_dict(cfg, state)


def _cmaes_from_config(cfg: dict[str, Any], inputs: list[str], outputs: list[str]) -> Algorithm:
    from .cmaes_adapter import CMAESAlgorithm

    return CMAESAlgorithm.from_config(cfg, inputs, outputs)


def _cmaes_from_state(cfg: dict[str, Any], state: Mapping[str, Any]) -> Algorithm:
    from .cmaes_adapter import CMAESAlgorithm

    return CMAESAlgorithm.from_state_dict(cfg, state)


ALGORITHMS: dict[str, AlgorithmEntry] = {
    "ens3": AlgorithmEntry("ens3", "ENS3: structure and weights by mutation and Poisson "
                           "selection, no crossover (ens3_mj/ens3)", _ens3_from_config,
                           _ens3_from_state, _ens3_check),
    "neat": AlgorithmEntry("neat", "NEAT (neat-python 2.0.0): topology and weights with "
                           "speciation and crossover", _neat_from_config, _neat_from_state,
                           _neat_check),
    "cmaes": AlgorithmEntry("cmaes", "CMA-ES (cmaes 0.13.1): the weights of a fixed, fully "
                            "recurrent network", _cmaes_from_config, _cmaes_from_state,
                            _cmaes_check),
}


def algorithm_name(cfg: Mapping[str, Any]) -> str:
    """The config's algorithm (runs written before the key existed are ENS3 runs)."""
    name = cfg.get("algorithm") or "ens3"
    if name not in ALGORITHMS:
        raise UserError(f"algorithm={name!r} unknown; use one of {', '.join(ALGORITHMS)}")
    if name == "ens3" and cfg.get("episodes_from"):
        raise UserError("episodes_from applies to algorithm=neat and cmaes (ENS3 draws its own "
                        "episode seeds); drop episodes_from= or choose another algorithm")
    return name


def check_algorithm(cfg: Mapping[str, Any], resuming: bool = False) -> None:
    """Every check of the algorithm's settings, without starting a run (evolve's check_config
    calls it before any folder is made). A resumed run's episode seeds are in its checkpoint,
    so the `episodes_from` folder is not read again (it may have moved, or been named
    relative to another working directory)."""
    name = algorithm_name(cfg)
    ALGORITHMS[name].check(cfg)
    if name != "ens3" and cfg.get("episodes_from") and not resuming:
        from .base import episode_seeds_from

        episode_seeds_from(cfg["episodes_from"], int(cfg["generations"]))


def create_algorithm(cfg: dict[str, Any], inputs: list[str], outputs: list[str]) -> Algorithm:
    """A new run of the config's algorithm."""
    return ALGORITHMS[algorithm_name(cfg)].from_config(cfg, list(inputs), list(outputs))


def restore_algorithm(cfg: dict[str, Any], state: Mapping[str, Any]) -> Algorithm:
    """The run of a checkpoint's state (its config says which algorithm wrote it)."""
    return ALGORITHMS[algorithm_name(cfg)].from_state_dict(cfg, state)
