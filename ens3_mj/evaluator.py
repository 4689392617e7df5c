"""Fast, exact evaluation: raw-MuJoCo rollouts identical to the dm_control tasks, in parallel.

`Rollout` compiles the task's MJCF once (the very model the composer task builds) and steps a
raw MjData through `Episode`, the same per-step code the composer task runs, so a genome's
trajectory, readings and fitness equal those of stepping `ens3_mj.load(task, seed)`.

`make_evaluator(spec, workers, kind)` gives an object with `evaluate(genomes, seed)`:
`LocalEvaluator` (this process), `PoolEvaluator` (persistent worker processes, each building
the model once; genomes travel as JSON dicts) or `RayEvaluator` (Ray actors). Results depend
only on (genome, seed), never on the worker count or the order of completion.
"""

from __future__ import annotations

import logging
import math
import multiprocessing as mp
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .config import TaskSpec
from .ens3.genome import Genome
from .ens3.network import Network
from .episode import Episode, episode_seed
from .sensors import scale_light, scale_proximity

log = logging.getLogger(__name__)


def compile_model(spec: TaskSpec) -> mujoco.MjModel:
    """The MjModel of the task, compiled from the composer task's own MJCF."""
    from dm_control import mjcf

    from .tasks import make_task

    task = make_task(spec)
    physics = mjcf.Physics.from_mjcf_model(task.root_entity.mjcf_model)
    return physics.model.ptr


def network_inputs(spec: TaskSpec, proximity: np.ndarray, light: np.ndarray) -> np.ndarray:
    """The network's input vector: the task's sensor groups, scaled, in config order."""
    parts = [scale_proximity(proximity) if g == "proximity" else scale_light(light)
             for g in spec.inputs]
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def worst_fitness(spec: TaskSpec) -> float:
    """Score of a failed rollout: the lowest fitness the task can give."""
    if spec.experiment == "obstacle":
        return -2.0 * spec.steps
    return 0.0


@dataclass
class RolloutResult:
    fitness: float
    steps: int
    collided: bool
    failed: bool = False
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    trace: dict[str, np.ndarray] = field(default_factory=dict)


class Rollout:
    """Roll genomes out on one compiled model (one per process)."""

    def __init__(self, spec: TaskSpec, noise: bool = True, model: mujoco.MjModel | None = None):
        self.spec = spec
        self.model = compile_model(spec) if model is None else model
        self.data = mujoco.MjData(self.model)
        self.episode = Episode(spec, self.model, noise=noise)
        self._warn = int(mujoco.mjtWarning.mjWARN_BADQACC)

    def run(self, genome: Genome, seed: int, trace: bool = False) -> RolloutResult:
        """One episode of `genome` from the first episode of `ens3_mj.load(task, seed)`."""
        m, d, ep, spec = self.model, self.data, self.episode, self.spec
        mujoco.mj_resetData(m, d)
        ep.reset(d, episode_seed(seed))
        net = Network(genome)
        net.reset()
        rec: dict[str, list] = {"pose": [ep.pose(d)], "proximity": [ep.proximity],
                                "light": [ep.light], "motors": [], "reward": [],
                                "lamps": [ep.lamp_positions(d)], "odometry": [ep.odometry(d)]}
        failed = False
        while not ep.done():
            action = net.step(network_inputs(spec, ep.proximity, ep.light))
            ep.step(d, action)
            if d.warning[self._warn].number or not math.isfinite(d.qpos[0]):
                failed = True
                break
            if trace:
                rec["pose"].append(ep.pose(d))
                rec["proximity"].append(ep.proximity)
                rec["light"].append(ep.light)
                rec["motors"].append(ep.motors)
                rec["reward"].append(ep.reward)
                rec["lamps"].append(ep.lamp_positions(d))
                rec["odometry"].append(ep.odometry(d))
        if failed:
            log.warning("rollout went numerically unstable at step %d (seed %d); scored as failed",
                        ep.t, seed)
            return RolloutResult(worst_fitness(spec), ep.t, ep.collided, True, ep.start_pose)
        result = RolloutResult(float(ep.fitness), ep.t, ep.collided, False, ep.start_pose)
        if trace:
            result.trace = {k: np.asarray(v, dtype=float) for k, v in rec.items()}
        return result


# -- population evaluation -------------------------------------------------------------------

class LocalEvaluator:
    """Evaluate in this process: the reference the parallel evaluators must equal."""

    def __init__(self, spec: TaskSpec, noise: bool = True) -> None:
        self.rollout = Rollout(spec, noise=noise)

    def evaluate(self, genomes: Sequence[Genome], seed: int) -> list[float]:
        return [self.rollout.run(g, seed).fitness for g in genomes]

    def close(self) -> None:
        pass


_WORKER: Rollout | None = None


def _worker_init(spec_dict: dict, noise: bool) -> None:
    global _WORKER
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _WORKER = Rollout(TaskSpec.from_config(spec_dict), noise=noise)


def _worker_run(genome_dict: dict, seed: int) -> float:
    assert _WORKER is not None
    return _WORKER.run(Genome.from_dict(genome_dict), seed).fitness


def spec_to_config(spec: TaskSpec) -> dict:
    """A TaskSpec back to the plain config dict it was read from (for other processes)."""
    r = spec.robot
    return {"task": spec.name, "experiment": spec.experiment, "inputs": list(spec.inputs),
            "steps": spec.steps, "terminate_on_collision": spec.terminate_on_collision,
            "robot": {"control_period": r.control_period, "physics_timestep": r.physics_timestep,
                      "max_speed": r.max_speed, "quantize_speed": r.quantize_speed,
                      "noise": dict(r.noise)},
            "arena": spec.arena, "fitness": dict(spec.fitness)}


class PoolEvaluator:
    """Persistent worker processes; a worker that dies is replaced and its work redone."""

    def __init__(self, spec: TaskSpec, workers: int, noise: bool = True) -> None:
        self.spec_dict = spec_to_config(spec)
        self.workers = workers
        self.noise = noise
        self._pool: ProcessPoolExecutor | None = None

    def _start(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                self.workers, mp_context=mp.get_context("forkserver"),
                initializer=_worker_init, initargs=(self.spec_dict, self.noise))
        return self._pool

    def evaluate(self, genomes: Sequence[Genome], seed: int) -> list[float]:
        payload = [g.to_dict() for g in genomes]
        results: list[float | None] = [None] * len(payload)
        for attempt in range(3):
            pool = self._start()
            todo = [i for i, r in enumerate(results) if r is None]
            futures = {i: pool.submit(_worker_run, payload[i], seed) for i in todo}
            try:
                for i, fut in futures.items():
                    results[i] = fut.result()
                return [float(r) for r in results]  # type: ignore[arg-type]
            except BrokenProcessPool:
                log.warning("an evaluation worker died; restarting the pool and redoing %d "
                            "evaluations (attempt %d)", sum(r is None for r in results),
                            attempt + 1)
                for i, fut in futures.items():
                    if results[i] is None and fut.done() and not fut.exception():
                        results[i] = fut.result()
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None
        raise RuntimeError("evaluation workers keep dying; see the log")

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class RayEvaluator:
    """The same evaluation on a Ray cluster: one actor per worker, each builds the model once."""

    def __init__(self, spec: TaskSpec, workers: int, address: str | None = None,
                 noise: bool = True) -> None:
        try:
            import ray
        except ImportError:
            from .errors import UserError

            raise UserError("evaluator=ray needs Ray: pip install -e '.[distributed]'") from None
        self.ray = ray
        self._own = not ray.is_initialized()
        if self._own:
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     ignore_reinit_error=True, **({} if address else {"num_cpus": workers}))
        actor_cls = ray.remote(num_cpus=1)(_RayWorker)
        spec_dict = spec_to_config(spec)
        self.actors = [actor_cls.remote(spec_dict, noise) for _ in range(max(1, workers))]

    def evaluate(self, genomes: Sequence[Genome], seed: int) -> list[float]:
        refs = [self.actors[i % len(self.actors)].run.remote(g.to_dict(), seed)
                for i, g in enumerate(genomes)]
        return [float(x) for x in self.ray.get(refs)]

    def close(self) -> None:
        for a in self.actors:
            self.ray.kill(a)
        self.actors = []
        if self._own:
            self.ray.shutdown()


class _RayWorker:
    def __init__(self, spec_dict: dict, noise: bool) -> None:
        _worker_init(spec_dict, noise)

    def run(self, genome_dict: dict, seed: int) -> float:
        return _worker_run(genome_dict, seed)


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def make_evaluator(spec: TaskSpec, workers: int = 0, kind: str = "pool",
                   ray_address: str | None = None, noise: bool = True):
    """`workers=0` means one per core; `workers=1` evaluates in this process."""
    from .errors import UserError

    n = default_workers() if workers <= 0 else workers
    if kind == "ray":
        return RayEvaluator(spec, n, ray_address, noise)
    if kind != "pool":
        raise UserError(f"evaluator={kind!r} unknown; use evaluator=pool or evaluator=ray")
    return LocalEvaluator(spec, noise) if n == 1 else PoolEvaluator(spec, n, noise)
