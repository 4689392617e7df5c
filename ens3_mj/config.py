"""Task configs: `tasks/NAME.yaml` composed with Hydra, `key=value` overrides, and TaskSpec.

A task config is data (YAML), never code. `compose(task, overrides)` gives the whole resolved
config of a run; `TaskSpec` is the part that defines the experiment (arena, robot, fitness).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from omegaconf import DictConfig, OmegaConf

from .errors import UserError
from .paths import tasks_dir

EXPERIMENTS = ("obstacle", "light")


def known_tasks() -> list[str]:
    return sorted(p.stem for p in tasks_dir().glob("*.yaml") if not p.stem.startswith("_"))


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def compose(task: str, overrides: list[str] | None = None) -> DictConfig:
    """Compose `tasks/<task>.yaml` with Hydra overrides like `seed=3 fitness.alpha=0.5`."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    tasks = known_tasks()
    if task not in tasks:
        raise UserError(f"unknown task {task!r}; known tasks: {', '.join(tasks)}")
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(tasks_dir()), version_base=None):
            cfg = hydra_compose(config_name=task, overrides=list(overrides or []))
    except (HydraException, OmegaConfBaseException) as exc:
        raise UserError(f"bad override: {_one_line(exc)} (see --help for the keys)") from None
    finally:
        GlobalHydra.instance().clear()
    OmegaConf.set_struct(cfg, False)
    return cfg


def to_dict(cfg: DictConfig | dict) -> dict[str, Any]:
    if isinstance(cfg, dict):
        return cfg
    return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]


@dataclass(frozen=True)
class RobotSpec:
    control_period: float = 0.04
    physics_timestep: float = 0.02
    max_speed: float = 10.0
    quantize_speed: bool = True
    noise: dict[str, float] = field(default_factory=lambda: {
        "proximity": 0.10, "proximity_floor": 10.0, "light": 0.05, "motor": 0.10})
    latency_steps: int = 1  # control periods between a reading and the network acting on it
    ir_model: str = "measured"  # IR proximity model, see ens3_mj.sensors (IR_MODELS)
    ir: dict[str, float] = field(default_factory=dict)  # ir_model=measured parameters


@dataclass(frozen=True)
class TaskSpec:
    """What defines one experiment: the arena, the robot, the inputs, the fitness."""

    name: str
    experiment: str
    inputs: tuple[str, ...]
    steps: int
    terminate_on_collision: bool
    robot: RobotSpec
    arena: dict[str, Any]
    fitness: dict[str, float]

    @property
    def substeps(self) -> int:
        return int(round(self.robot.control_period / self.robot.physics_timestep))

    @property
    def uses_light(self) -> bool:
        return "light" in self.inputs or self.experiment == "light"

    @property
    def input_labels(self) -> list[str]:
        labels: list[str] = []
        for group in self.inputs:
            prefix = {"proximity": "ir", "light": "ls"}[group]
            labels += [f"{prefix}{i}" for i in range(8)]
        return labels

    @classmethod
    def from_config(cls, cfg: DictConfig | dict) -> TaskSpec:
        c = to_dict(cfg)
        validate_robot_world(c.get("robot") or {})
        try:
            robot = RobotSpec(**_robot_keys(c.get("robot", {})))
            spec = cls(
                name=str(c["task"]),
                experiment=str(c["experiment"]),
                inputs=tuple(c["inputs"]),
                steps=int(c["steps"]),
                terminate_on_collision=bool(c.get("terminate_on_collision", False)),
                robot=robot,
                arena=dict(c["arena"]),
                fitness={k: float(v) for k, v in (c.get("fitness") or {}).items()},
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"task config is incomplete or malformed ({_one_line(exc)}); "
                            "start from one of tasks/*.yaml") from None
        spec.validate()
        return spec

    def validate(self) -> None:
        if self.experiment not in EXPERIMENTS:
            raise UserError(f"experiment {self.experiment!r} unknown; use one of {EXPERIMENTS}")
        bad = [g for g in self.inputs if g not in ("proximity", "light")]
        if bad or not self.inputs:
            raise UserError(f"inputs {list(self.inputs)} invalid; use [proximity] or "
                            "[proximity, light]")
        if self.steps < 1:
            raise UserError(f"steps={self.steps} must be at least 1")
        r = self.robot
        if r.physics_timestep <= 0 or r.control_period <= 0:
            raise UserError("robot.control_period and robot.physics_timestep must be positive")
        ratio = r.control_period / r.physics_timestep
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise UserError(f"robot.control_period={r.control_period} must be a whole multiple "
                            f"of robot.physics_timestep={r.physics_timestep}")
        if not 0 < r.max_speed <= 127:
            raise UserError(f"robot.max_speed={r.max_speed} must be in (0, 127] speed units")
        _validate_ir(r)
        if self.experiment == "light":
            missing = {"alpha", "beta", "gamma"} - set(self.fitness)
            if missing:
                raise UserError(f"light fitness needs {sorted(missing)}; add fitness.NAME=VALUE")


def validate_robot_world(robot: dict[str, Any]) -> None:
    """Check the motion-noise and latency keys (issue 11) before anything is built."""
    noise = robot.get("noise") or {}
    if "motor" in noise:
        v = noise["motor"]
        ok = isinstance(v, int | float) and not isinstance(v, bool) and v == v and 0 <= v < 1
        if not ok:
            raise UserError(f"robot.noise.motor={v!r} invalid; use a number in [0, 1) (0.1 = "
                            "the paper's +-10 % per wheel, 0 = no motion noise)")
    if "latency_steps" in robot:
        v = robot["latency_steps"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise UserError(f"robot.latency_steps={v!r} invalid; use a whole number >= 0 "
                            "(control periods; 0 = none, 1 = the serial link's)")


def _robot_keys(robot: dict[str, Any]) -> dict[str, Any]:
    """The robot section; one without ir_model was written before the key existed (a run's
    saved config.yaml), when the only IR model was roadnarrows: replays and resumes of such
    runs keep it; likewise latency 0 and no motion noise. New configs get every key from
    tasks/_defaults.yaml."""
    if not isinstance(robot, dict):
        return robot
    out = dict(robot)
    if "ir_model" not in out:
        out["ir_model"] = "roadnarrows"
    # likewise the world of issue 11's motion: no latency, no motion noise before the keys
    out.setdefault("latency_steps", 0)
    if isinstance(out.get("noise"), dict) and "motor" not in out["noise"]:
        out["noise"] = {**out["noise"], "motor": 0.0}
    return out


def _finite_nonneg(key: str, value: Any) -> None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v >= 0):
        raise UserError(f"{key}={value!r} must be a finite number >= 0")


def _validate_ir(r: RobotSpec) -> None:
    """robot.ir_model, robot.ir.* and the proximity noise levels (one line each, exit 2)."""
    from .sensors import IR_MODELS, MEASURED_IR_DEFAULTS

    if r.ir_model not in IR_MODELS:
        raise UserError(f"robot.ir_model={r.ir_model!r} unknown; use one of "
                        f"{', '.join(IR_MODELS)}")
    if not isinstance(r.ir, dict):
        raise UserError(f"robot.ir={r.ir!r} must be a mapping of "
                        f"{', '.join(MEASURED_IR_DEFAULTS)}")
    for key, value in r.ir.items():
        if key not in MEASURED_IR_DEFAULTS:
            raise UserError(f"robot.ir.{key} unknown; known keys: "
                            f"{', '.join(MEASURED_IR_DEFAULTS)}")
        _finite_nonneg(f"robot.ir.{key}", value)
    for key in ("proximity", "proximity_floor"):
        if key in (r.noise or {}):
            _finite_nonneg(f"robot.noise.{key}", r.noise[key])


def load_spec(task: str | TaskSpec, overrides: list[str] | None = None) -> TaskSpec:
    if isinstance(task, TaskSpec):
        return task
    return TaskSpec.from_config(compose(task, overrides))
