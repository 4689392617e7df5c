"""The ENS3 variation operator V: structural and parametric mutation of one network.

One pass applies, in this order (NERD's chain order: deletions before insertions, parameters
last), each with a fixed per-neuron or per-synapse probability:

1. delete hidden neurons (with all their synapses),
2. delete synapses,
3. insert neurons: a chosen non-input neuron t gets a new hidden pre-synaptic neuron h with one
   incoming synapse from a random existing neuron and the synapse h -> t, so h is functional,
4. insert synapses: a chosen non-input neuron gets one new synapse from a random source that
   does not project to it yet (self-loops allowed),
5. perturb biases (only if ``evolve_bias``), 6. perturb weights; both Gaussian, then clipped.

See docs/algorithm.md for the defaults and their justification.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ens3_mj.defaults import default
from ens3_mj.ens3.genome import Genome
from ens3_mj.errors import UserError

# field name -> kind: prob in [0,1]; nonneg float >= 0; pos float > 0; bool; count int >= 0
_KINDS: dict[str, str] = {
    "p_insert_neuron": "prob",
    "p_delete_neuron": "prob",
    "p_insert_synapse": "prob",
    "p_delete_synapse": "prob",
    "p_change_weight": "prob",
    "sigma_weight": "nonneg",
    "p_change_bias": "prob",
    "sigma_bias": "nonneg",
    "evolve_bias": "bool",
    "weight_bound": "pos",
    "bias_bound": "pos",
    "new_weight": "nonneg",
    "max_hidden": "count",
    "require_change": "bool",
    "chain": "choice",
}
#: Operator chains: ours (the per-element rates of VariationParams) and NERD's, with NERD's
#: default rates (docs/reference/ens3.md section 1.3), for comparison.
CHAINS = ("ens3mj", "nerd")
#: NERD's ENS3 chain defaults: (trials, probability per trial) of each structural operator,
#: new synapse weights U(-10, 10) (inserted at 0, then InitSynapses), new biases U(-2, 2),
#: weight and bias changes N(0, 1) with probability 0.5 each.
NERD = {"remove_neuron": (5, 0.5), "remove_synapse": (5, 0.5), "remove_bias": (10, 0.05),
        "insert_neuron": (5, 0.5), "insert_synapse": (10, 0.5), "insert_bias": (10, 0.05),
        "new_weight": 10.0, "new_bias": 2.0, "p_change": 0.5, "sigma": 1.0}

def _default(name: str) -> Any:
    """A dataclass default factory: variation.`name` of tasks/_defaults.yaml."""
    return dataclasses.field(default_factory=lambda: default(f"variation.{name}"))


#: How many times a pass is redrawn when ``require_change`` finds the child equal to its parent.
MAX_TRIES = 100


def check_field(name: str, value: Any, where: str = "variation") -> Any:
    """Validate one VariationParams field; return it coerced (int -> float for float fields)."""
    kind = _KINDS.get(name)
    if kind is None:
        raise UserError(f"{where}: unknown key {name!r}; valid keys are {', '.join(_KINDS)}")
    key = f"{where}.{name}"
    if kind == "choice":
        if value not in CHAINS:
            raise UserError(f"{key} must be one of {', '.join(CHAINS)}, got {value!r}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise UserError(f"{key} must be true or false, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise UserError(f"{key} must be a number, got {value!r}")
    if kind == "count":
        if not isinstance(value, int) or value < 0:
            raise UserError(f"{key} must be a whole number >= 0, got {value!r}")
        return value
    value = float(value)
    if not math.isfinite(value):
        raise UserError(f"{key} must be a finite number, got {value!r}")
    if kind == "prob" and not 0.0 <= value <= 1.0:
        raise UserError(f"{key} is a probability and must lie in [0, 1], got {value!r}")
    if kind == "nonneg" and value < 0.0:
        raise UserError(f"{key} must be >= 0, got {value!r}")
    if kind == "pos" and value <= 0.0:
        raise UserError(f"{key} must be > 0, got {value!r}")
    return value


@dataclass
class VariationParams:
    """Per-element mutation probabilities and step sizes (defaults: docs/algorithm.md)."""

    # Every default is tasks/_defaults.yaml's `variation` section (the one source; the
    # meaning of each key is commented there and justified in docs/algorithm.md)
    p_insert_neuron: float = _default("p_insert_neuron")  # per non-input neuron
    p_delete_neuron: float = _default("p_delete_neuron")  # per hidden neuron
    p_insert_synapse: float = _default("p_insert_synapse")  # per non-input neuron
    p_delete_synapse: float = _default("p_delete_synapse")  # per synapse
    p_change_weight: float = _default("p_change_weight")  # per synapse
    sigma_weight: float = _default("sigma_weight")  # Gaussian weight step
    p_change_bias: float = _default("p_change_bias")  # per non-input neuron, with evolve_bias
    sigma_bias: float = _default("sigma_bias")  # Gaussian bias step
    evolve_bias: bool = _default("evolve_bias")  # False: biases are never touched (all 0)
    weight_bound: float = _default("weight_bound")  # weights clipped to [-bound, bound]
    bias_bound: float = _default("bias_bound")  # biases clipped to [-bound, bound]
    new_weight: float = _default("new_weight")  # new synapse weight ~ U(-new_weight, new_weight)
    max_hidden: int = _default("max_hidden")  # no neuron insertion beyond this many hidden
    require_change: bool = _default("require_change")  # redraw a pass that changed nothing
    chain: str = _default("chain")  # "nerd": NERD's operator chain and rates (NERD), bounds,
    #                                 max_hidden and evolve_bias from here

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            setattr(self, f.name, check_field(f.name, getattr(self, f.name), "variation"))

    @classmethod
    def from_mapping(
        cls, mapping: Mapping[str, Any] | None, where: str = "variation"
    ) -> VariationParams:
        """Build from a config mapping; unknown keys, wrong types, bad ranges -> UserError."""
        if mapping is None:
            return cls()
        if not isinstance(mapping, Mapping):
            raise UserError(f"{where} must be a mapping of parameter: value, got {mapping!r}")
        values = {str(k): check_field(str(k), v, where) for k, v in mapping.items()}
        return cls(**values)

    def with_overrides(
        self, overrides: Mapping[str, Any], where: str = "schedule"
    ) -> VariationParams:
        """A copy with some fields replaced (validated), used by generation schedules."""
        values = {str(k): check_field(str(k), v, where) for k, v in overrides.items()}
        return dataclasses.replace(self, **values)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def mutate(genome: Genome, params: VariationParams, rng: np.random.Generator) -> Genome:
    """Return a mutated copy of ``genome`` (the argument is never modified).

    All random draws happen in a canonical order (hidden list order, outputs before hidden,
    synapses sorted by (source, target)), so the result depends only on the genome's content,
    the parameters and the generator state. With ``require_change`` the pass is redrawn (from
    the parent, continuing the same generator) until the child differs, at most MAX_TRIES times:
    an unchanged child would only re-evaluate its parent.
    """
    tries = MAX_TRIES if params.require_change else 1
    child = genome
    once = _mutate_nerd if params.chain == "nerd" else _mutate_once
    for _ in range(tries):
        child = once(genome, params, rng)
        if not params.require_change or not _same_network(child, genome):
            break
    return child


def _same_network(a: Genome, b: Genome) -> bool:
    return a.hidden == b.hidden and a.synapses == b.synapses and a.bias == b.bias


def _mutate_once(parent: Genome, p: VariationParams, rng: np.random.Generator) -> Genome:
    g = parent.copy()
    g.meta = {}
    syn = g.synapses
    bias = g.bias

    # 1. delete hidden neurons (and every synapse that touches them)
    if g.hidden and p.p_delete_neuron > 0.0:
        u = rng.random(len(g.hidden))
        doomed = {h for h, x in zip(g.hidden, u, strict=True) if x < p.p_delete_neuron}
        if doomed:
            g.hidden = [h for h in g.hidden if h not in doomed]
            for h in doomed:
                del bias[h]
            for key in [k for k in syn if k[0] in doomed or k[1] in doomed]:
                del syn[key]

    # 2. delete synapses
    if syn and p.p_delete_synapse > 0.0:
        keys = sorted(syn)
        u = rng.random(len(keys))
        for key, x in zip(keys, u, strict=True):
            if x < p.p_delete_synapse:
                del syn[key]

    # 3. insert neurons: target t gets a new hidden neuron h with src -> h -> t
    if p.p_insert_neuron > 0.0:
        targets = g.noninput_ids
        u = rng.random(len(targets))
        for t, x in zip(targets, u, strict=True):
            if x >= p.p_insert_neuron or len(g.hidden) >= p.max_hidden:
                continue
            pool = g.neuron_ids
            src = pool[int(rng.integers(len(pool)))]
            h = g.next_id
            g.next_id += 1
            g.hidden.append(h)
            bias[h] = 0.0
            syn[(src, h)] = _new_weight(p, rng)
            syn[(h, t)] = _new_weight(p, rng)

    # 4. insert synapses: one new incoming synapse for a chosen non-input neuron
    if p.p_insert_synapse > 0.0:
        targets = g.noninput_ids
        u = rng.random(len(targets))
        chosen = [t for t, x in zip(targets, u, strict=True) if x < p.p_insert_synapse]
        if chosen:
            pool = g.neuron_ids
            for t in chosen:
                free = [s for s in pool if (s, t) not in syn]
                if free:
                    s = free[int(rng.integers(len(free)))]
                    syn[(s, t)] = _new_weight(p, rng)

    # 5. perturb biases
    if p.evolve_bias and p.p_change_bias > 0.0:
        ids = g.noninput_ids
        u = rng.random(len(ids))
        hit = [nid for nid, x in zip(ids, u, strict=True) if x < p.p_change_bias]
        if hit:
            steps = rng.normal(0.0, p.sigma_bias, size=len(hit))
            for nid, d in zip(hit, steps.tolist(), strict=True):
                bias[nid] = _clip(bias[nid] + d, p.bias_bound)

    # 6. perturb weights
    if syn and p.p_change_weight > 0.0:
        keys = sorted(syn)
        u = rng.random(len(keys))
        hit = [k for k, x in zip(keys, u, strict=True) if x < p.p_change_weight]
        if hit:
            steps = rng.normal(0.0, p.sigma_weight, size=len(hit))
            for key, d in zip(hit, steps.tolist(), strict=True):
                syn[key] = _clip(syn[key] + d, p.weight_bound)
    return g


def _new_weight(p: VariationParams, rng: np.random.Generator) -> float:
    return _clip(float(rng.uniform(-p.new_weight, p.new_weight)), p.weight_bound)


def _clip(x: float, bound: float) -> float:
    return min(bound, max(-bound, x))


def _mutate_nerd(parent: Genome, p: VariationParams, rng: np.random.Generator) -> Genome:
    """One pass of NERD's ENS3 chain in its order (remove neurons, synapses, biases; insert
    neurons, synapses, biases; change biases, weights) with its default rates (NERD): each
    structural operator makes `trials` attempts of probability `p`; a new neuron comes
    without synapses, a new synapse joins any neuron to any non-input neuron (self-loops and
    recurrence allowed, no duplicates) with a weight drawn from U(-10, 10). Bias operators
    run only when ``evolve_bias``; weights and biases are clipped to the bounds of ``p``."""
    g = parent.copy()
    g.meta = {}
    syn, bias = g.synapses, g.bias

    def trials(name: str) -> int:
        n, prob = NERD[name]
        return int(np.sum(rng.random(n) < prob))

    for _ in range(trials("remove_neuron")):
        if g.hidden:
            h = g.hidden.pop(int(rng.integers(len(g.hidden))))
            del bias[h]
            for key in [k for k in syn if h in k]:
                del syn[key]
    for _ in range(trials("remove_synapse")):
        if syn:
            keys = sorted(syn)
            del syn[keys[int(rng.integers(len(keys)))]]
    if p.evolve_bias:
        for _ in range(trials("remove_bias")):
            ids = g.noninput_ids
            bias[ids[int(rng.integers(len(ids)))]] = 0.0
    for _ in range(trials("insert_neuron")):
        if len(g.hidden) < p.max_hidden:
            g.hidden.append(g.next_id)
            bias[g.next_id] = 0.0
            g.next_id += 1
    for _ in range(trials("insert_synapse")):
        pool, targets = g.neuron_ids, g.noninput_ids
        s = pool[int(rng.integers(len(pool)))]
        t = targets[int(rng.integers(len(targets)))]
        if (s, t) not in syn:
            syn[(s, t)] = _clip(float(rng.uniform(-NERD["new_weight"], NERD["new_weight"])),
                                p.weight_bound)
    if p.evolve_bias:
        for _ in range(trials("insert_bias")):
            zero = [n for n in g.noninput_ids if bias[n] == 0.0]
            if zero:
                n = zero[int(rng.integers(len(zero)))]
                bias[n] = _clip(float(rng.uniform(-NERD["new_bias"], NERD["new_bias"])),
                                p.bias_bound)
        for n in g.noninput_ids:
            if bias[n] != 0.0 and rng.random() < NERD["p_change"]:
                bias[n] = _clip(bias[n] + float(rng.normal(0.0, NERD["sigma"])), p.bias_bound)
    for key in sorted(syn):
        if rng.random() < NERD["p_change"]:
            syn[key] = _clip(syn[key] + float(rng.normal(0.0, NERD["sigma"])), p.weight_bound)
    return g
