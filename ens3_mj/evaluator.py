"""The evaluation's old home, kept so that `from ens3_mj.evaluator import ...` keeps working:
everything here is re-exported from the `ens3_mj.evaluation` package (engine, single
rollouts, local, pool and Ray evaluators), where new code should import it from."""

from __future__ import annotations

from .evaluation import (
    DEFAULT_SLOTS,
    DIE_ENV,
    RAY_CONNECT_TIMEOUT,
    RAY_INIT_TIMEOUT,
    EvalResult,
    Evaluator,
    LocalEvaluator,
    Lockstep,
    PoolEvaluator,
    RayEvaluator,
    Rollout,
    RolloutResult,
    SafeGrid,
    WorkersDied,
    check_ray_address,
    compile_model,
    default_workers,
    make_evaluator,
    network_inputs,
    spec_to_config,
    worst_fitness,
)

__all__ = [
    "DEFAULT_SLOTS", "DIE_ENV", "RAY_CONNECT_TIMEOUT", "RAY_INIT_TIMEOUT", "EvalResult",
    "Evaluator",
    "LocalEvaluator", "Lockstep", "PoolEvaluator", "RayEvaluator", "Rollout", "RolloutResult",
    "SafeGrid", "WorkersDied", "check_ray_address", "compile_model", "default_workers",
    "make_evaluator", "network_inputs", "spec_to_config", "worst_fitness",
]
