"""ENS3 core (pure numpy): genome, network, variation, selection, ask/tell algorithm."""

from ens3_mj.ens3.algorithm import ENS3, ENS3Config, GenerationResult
from ens3_mj.ens3.genome import Genome
from ens3_mj.ens3.network import Network, bistable_interval, hysteresis, self_loop
from ens3_mj.ens3.selection import expected_offspring, ranks, select
from ens3_mj.ens3.variation import VariationParams, mutate

__all__ = [
    "ENS3",
    "ENS3Config",
    "GenerationResult",
    "Genome",
    "Network",
    "VariationParams",
    "bistable_interval",
    "expected_offspring",
    "hysteresis",
    "mutate",
    "ranks",
    "select",
    "self_loop",
]
