"""A saved genome as a policy: what a researcher runs from Python, with the input scaling of
the evaluator inside, so `act(observation)` drives the dm_control task (or a Gymnasium loop)
exactly as evolution scored it."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .config import TaskSpec, load_spec
from .ens3.genome import Genome
from .ens3.network import Network
from .errors import UserError
from .evaluation.engine import network_inputs

MOTORS = 2


class Controller:
    """A genome's recurrent network for one task: `reset()` at an episode's start, then
    `act(observation) -> [motor_left, motor_right]` per control step. The readings' latency
    (`robot.latency_steps`) is the task's: its observations are already that old.

    Also a dm_control policy: `controller(time_step)` resets itself on the first step."""

    def __init__(self, genome: Genome, spec: TaskSpec) -> None:
        spec_for(genome, spec)
        self.genome = genome
        self.spec = spec
        self.network = Network(genome)
        self.network.reset()

    @classmethod
    def load(cls, path: str | Path, task: str | TaskSpec | None = None,
             overrides: list[str] | None = None) -> Controller:
        """From a genome file or a run folder (its best.json, the validated winner). The task
        defaults to the run's own config.yaml (its world and inputs), found beside the file."""
        path = Path(path)
        genome = load_genome(path)
        if task is None:
            from .rundir import RunDir

            run = path if path.is_dir() else path.parent
            if not (run / "config.yaml").is_file():
                raise UserError(f"{path} has no config.yaml beside it to say its task; give "
                                "task=NAME (e.g. controller(path, task='light'))")
            return cls(genome, TaskSpec.from_config(RunDir(run).load_config()))
        return cls(genome, load_spec(task, overrides) if not isinstance(task, TaskSpec)
                   else task)

    def reset(self) -> None:
        """Zero the network's state (a new episode)."""
        self.network.reset()

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        """The motor signals in [-1, 1] for one control step's readings (`proximity`, `light`:
        raw sensor values, as the task observes them)."""
        x = network_inputs(self.spec, np.asarray(observation["proximity"], dtype=np.float64),
                           np.asarray(observation["light"], dtype=np.float64))
        return self.network.step(x).copy()

    def __call__(self, time_step: Any) -> np.ndarray:
        if time_step.first():
            self.reset()
        return self.act(time_step.observation)


def load_genome(genome: Genome | str | Path | None) -> Genome:
    """A genome from a genome file or a run folder (its best.json, the validated winner)."""
    if isinstance(genome, Genome):
        return genome
    if genome is None or genome == "":
        raise UserError("genome=PATH is required (e.g. genome=runs/light-seed0/best.json)")
    path = Path(genome)
    if path.is_dir():
        from .rundir import RunDir

        path = RunDir(path).best_file
    if not path.is_file():
        raise UserError(f"genome file {path} not found; give a genome JSON or a run directory")
    return Genome.load(path)


def spec_for(genome: Genome, task: str | TaskSpec) -> TaskSpec:
    """The task's spec, once the genome fits it: two motor outputs, the task's inputs."""
    spec = task if isinstance(task, TaskSpec) else load_spec(task)
    if len(genome.outputs) != MOTORS:
        raise UserError(f"the genome has {len(genome.outputs)} output(s) {genome.outputs[:4]} "
                        f"but a Khepera has {MOTORS} motors; give a genome evolved with the "
                        "two outputs motor_left, motor_right")
    if list(genome.inputs) != spec.input_labels:
        raise UserError(f"the genome's {len(genome.inputs)} inputs do not match task "
                        f"{spec.name}'s {len(spec.input_labels)} inputs (the genome's "
                        f"{genome.inputs[:3]}..., the task's {spec.input_labels[:3]}...); "
                        "pick the task it was evolved for")
    return spec


def controller(path: str | Path, task: str | TaskSpec | None = None,
               overrides: list[str] | None = None) -> Controller:
    """`Controller.load`: a saved genome (file or run folder) as a policy for its task."""
    return Controller.load(path, task, overrides)
