"""Task configs: `tasks/NAME.yaml` composed with Hydra, `key=value` overrides, and TaskSpec.

A task config is data (YAML), never code. `compose(task, overrides)` gives the whole resolved
config of a run; `TaskSpec` is the part that defines the experiment (arena, robot, fitness).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any, NoReturn

from omegaconf import DictConfig, OmegaConf

from .defaults import default
from .errors import UserError
from .files import MAX_FILE_BYTES  # noqa: F401 - one of the limits, re-exported
from .layout import ArenaLayout
from .paths import tasks_dir

EXPERIMENTS = ("obstacle", "light")


def known_tasks() -> list[str]:
    return sorted(p.stem for p in tasks_dir().glob("*.yaml") if not p.stem.startswith("_"))


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


_KEY = None  # compiled on first use (re)


def _top_level_comma(value: str) -> bool:
    """Whether `value` holds a comma outside brackets, braces and quotes (Hydra's sweep)."""
    depth, quote = 0, ""
    for ch in value:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            return True
    return False


def check_overrides(overrides: list[str]) -> None:
    """Every `key=value` word before Hydra reads it: a dotted key (at most 200 characters),
    given once, no `hydra.*` key (they do nothing here), a literal value (no `${...}`
    interpolation) and one value (no sweep). One UserError naming the word otherwise."""
    import re

    global _KEY
    if _KEY is None:
        # Hydra's own prefixes stay Hydra's: +key (add), ++key (add or set), ~key (delete)
        _KEY = re.compile(r"(\+\+|\+|~)?[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
    seen: dict[str, str] = {}
    for word in overrides:
        key, sep, value = str(word).partition("=")
        shown = word if len(word) <= 60 else word[:57] + "..."
        if not sep and word.startswith("~") and _KEY.fullmatch(word):
            continue  # ~key: Hydra deletes the key (the schema then names what is missing)
        if not sep:
            raise UserError(f"argument {shown!r} is not key=value (see --help for the keys)")
        if len(key) > 200 or not _KEY.fullmatch(key):
            raise UserError(f"{shown!r}: {key[:40]!r} is not a config key (keys are dotted "
                            "names like robot.max_speed; see --help)")
        key = key.lstrip("+~")
        if key == "hydra" or key.startswith("hydra."):
            raise UserError(f"{key} does nothing in ens3-mj (a run's folder is out=DIR, its "
                            "log is log.*); remove it")
        if key in seen:
            raise UserError(f"{key} is given twice ({key}={seen[key][:30]} and "
                            f"{key}={value[:30]}); give it once")
        seen[key] = value
        if "${" in value:
            raise UserError(f"{shown}: values are literal (interpolations ${{...}} are not "
                            "resolved); write the value itself")
        if _top_level_comma(value):
            raise UserError(f"{shown} gives several values; a run takes one (a list is "
                            f"{key}=[a,b]); only seed= sweeps (seed=0,1,2 runs one folder per "
                            "seed); for other factors python -m ens3_mj.study")


def compose(task: str, overrides: list[str] | None = None) -> DictConfig:
    """Compose `tasks/<task>.yaml` (or a task file `path/x.yaml`) with Hydra overrides like
    `seed=3 fitness.alpha=0.5`."""
    tasks = known_tasks()
    if str(task).endswith((".yaml", ".yml")):
        return _compose_file(Path(task), overrides)
    if task not in tasks:
        raise UserError(f"unknown task {task!r}; known tasks: {', '.join(tasks)} (or "
                        "task=path/to/file.yaml)")
    return _compose_in(tasks_dir(), task, overrides)


def _compose_file(path: Path, overrides: list[str] | None) -> DictConfig:
    """A task file outside the package, composed with the package's tasks beside it (its
    `defaults` may name _defaults or any task, e.g. obstacle); its task name is its stem, and a
    `task:` the file itself gives must say the same. The run folder's config.yaml is the
    resolved config, so resume and replay never need the file again."""
    import shutil
    import tempfile

    from .files import loads_yaml

    if not path.is_file():
        raise UserError(f"task file {path} not found; give task=NAME (known: "
                        f"{', '.join(known_tasks())}) or the path of a .yaml file")
    name = path.stem
    if name in known_tasks() or name.startswith("_") or not name.replace("_", "").isalnum():
        raise UserError(f"task file {path}: name it something other than a package task and "
                        "with letters, digits and _ only (its name is the file's stem)")
    own = loads_yaml(path.read_text(encoding="utf-8"), str(path))
    if not isinstance(own, dict):
        raise UserError(f"task file {path} is not a mapping of keys; start from tasks/*.yaml")
    if own.get("task", name) != name:
        raise UserError(f"task file {path} says task: {own['task']}; a task file's name is its "
                        f"stem: write task: {name} or leave task: out")
    with tempfile.TemporaryDirectory(prefix="ens3-mj-task-") as d:
        for f in tasks_dir().glob("*.yaml"):
            shutil.copyfile(f, Path(d) / f.name)
        shutil.copyfile(path, Path(d) / f"{name}.yaml")
        cfg = _compose_in(Path(d), name, overrides)
    cfg.task = name  # inherited from the task it builds on otherwise
    return cfg


#: override keys that need no default in the task files (`_compose_in`)
ADDABLE = ("fitness.function",)


def _compose_in(folder: Path, task: str, overrides: list[str] | None) -> DictConfig:
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    check_overrides(list(overrides or []))
    # keys a task file may lack: added if missing (Hydra's ++), so that a run without them
    # keeps its config.yaml (and fingerprint) as before
    overrides = [f"++{o}" if o.split("=", 1)[0] in ADDABLE else o for o in overrides or []]
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(folder), version_base=None):
            cfg = hydra_compose(config_name=task, overrides=overrides)
    except RecursionError:
        raise UserError("an override is nested too deeply; simplify it") from None
    except (HydraException, OmegaConfBaseException) as exc:
        text = _one_line(exc)
        if "To append to your config use +" in text:  # Hydra's hint: a new key, which the
            key = text.split("'")[1] if "'" in text else text  # schema refuses anyway
            raise UserError(f"unknown key {key!r}; {did_you_mean(key)}") from None
        raise UserError(f"bad override: {text} (see --help for the keys)") from None
    finally:
        GlobalHydra.instance().clear()
    OmegaConf.set_struct(cfg, False)
    validate_config(to_dict(cfg), f"task {task}")
    return cfg


def to_dict(cfg: DictConfig | dict) -> dict[str, Any]:
    if isinstance(cfg, dict):
        return cfg
    return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]


def _robot_default(key: str, kind: type | None = None) -> Any:
    """A dataclass default factory: robot.`key` of tasks/_defaults.yaml (the one source)."""
    return field(default_factory=lambda: default(f"robot.{key}") if kind is None
                 else kind(default(f"robot.{key}")))


@dataclass(frozen=True)
class RobotSpec:
    """The config's `robot` section; every default is tasks/_defaults.yaml's."""

    control_period: float = _robot_default("control_period", float)
    physics_timestep: float = _robot_default("physics_timestep", float)
    max_speed: float = _robot_default("max_speed", float)
    quantize_speed: bool = _robot_default("quantize_speed", bool)
    noise: dict[str, float] = field(default_factory=lambda: {
        k: float(v) for k, v in default("robot.noise").items()})
    #: control periods between a reading and the network acting on it
    latency_steps: int = _robot_default("latency_steps", int)
    ir_model: str = _robot_default("ir_model", str)  # see ens3_mj.sensors (IR_MODELS)
    ir: dict[str, float] = field(default_factory=dict)  # ir_model=measured: overrides

    def noise_level(self, name: str) -> float:
        """robot.noise.`name` (proximity, proximity_floor, light, motor), the default if unset."""
        noise = self.noise or {}
        return float(noise[name] if name in noise else default(f"robot.noise.{name}"))


#: The network's input groups: label prefix and size. `constant` is one input neuron that reads
#: 1.0 (a drive the network can wire to its motors with evolved synapses while the biases stay
#: zero, as the paper fixes them).
INPUT_GROUPS = {"proximity": ("ir", 8), "light": ("ls", 8), "constant": ("c", 1)}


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

    @cached_property
    def layout(self) -> ArenaLayout:
        """The arena, typed (ens3_mj.layout): what the MJCF, clearance and drawings use."""
        return ArenaLayout.from_config(self.arena)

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
            prefix, n = INPUT_GROUPS[group]
            labels += [f"{prefix}{i}" for i in range(n)]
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
                fitness={k: (str(v) if k in ("variant", "function") else float(v))
                         for k, v in (c.get("fitness") or {}).items()
                         if not (k == "function" and v is None)},
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"task config is incomplete or malformed ({_one_line(exc)}); "
                            "start from one of tasks/*.yaml") from None
        spec.validate()
        return spec

    def to_config(self) -> dict[str, Any]:
        """The inverse of `from_config`: the plain config dict this spec is read from, as the
        pool and Ray workers receive it (`from_config(spec.to_config()) == spec`)."""
        return {"task": self.name, "experiment": self.experiment, "inputs": list(self.inputs),
                "steps": self.steps, "terminate_on_collision": self.terminate_on_collision,
                "robot": asdict(self.robot),  # every robot key, new ones included
                "arena": self.arena, "fitness": dict(self.fitness)}

    def validate(self) -> None:
        if self.experiment not in EXPERIMENTS:
            raise UserError(f"experiment {self.experiment!r} unknown; use one of {EXPERIMENTS}")
        bad = [g for g in self.inputs if g not in INPUT_GROUPS]
        if bad or not self.inputs or "proximity" not in self.inputs:
            raise UserError(f"inputs {list(self.inputs)} invalid; use [proximity] or "
                            "[proximity, light], optionally with constant")
        if self.steps < 1:
            raise UserError(f"steps={self.steps} must be at least 1")
        r = self.robot
        if r.physics_timestep <= 0 or r.control_period <= 0:
            raise UserError("robot.control_period and robot.physics_timestep must be positive")
        ratio = r.control_period / r.physics_timestep
        if round(ratio) > MAX_SUBSTEPS:
            raise UserError(f"robot.control_period={r.control_period} / robot.physics_timestep="
                            f"{r.physics_timestep} is {round(ratio)} physics steps per control "
                            f"step, more than {MAX_SUBSTEPS}; raise the timestep or shorten the "
                            "period (docs/limits.md)")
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
        check_fitness_keys(self.experiment, self.fitness)
        if self.fitness_function:
            from .fitness import load_function

            load_function(self.fitness_function)  # one line if it does not resolve

    @property
    def fitness_function(self) -> str | None:
        """The user's per-step fitness (`fitness.function: module:name`), or None."""
        return str(self.fitness["function"]) if self.fitness.get("function") else None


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


# -- the config schema -----------------------------------------------------------------------
#
# One table says what every key of a run config may hold; `validate_config` checks a whole
# config against it where the config is loaded (compose, a run's config.yaml), so a bad value
# ends in one line naming the key instead of a traceback deep in a run. A key that neither the
# table nor tasks/_defaults.yaml knows is refused: it would be silently ignored.

#: Hard limits (docs: README "Bad input"). Each bounds memory or time, far beyond paper scale.
MAX_SEED = 2**32 - 1  # numpy's legacy RandomState (episode seeds) takes seeds below 2**32
MAX_POPULATION = 10_000
MAX_GENERATIONS = 1_000_000
MAX_STEPS = 100_000  # noise tables are drawn per step up front: 100k steps ~ 13 MB per seed
MAX_SUBSTEPS = 1000  # physics steps per control step (the default is 2)
MAX_EPISODES = 100  # episodes per evaluation (each one a full rollout)
MAX_VALIDATION = 1000  # validation episodes per candidate
MAX_HIDDEN = 1000  # also the genome files' limit (ens3_mj.ens3.genome.MAX_HIDDEN)
WORKERS_PER_CORE = 4



def max_workers() -> int:
    """Most evaluation processes a run may start: a small multiple of this machine's cores."""
    return WORKERS_PER_CORE * (os.cpu_count() or 1)


@dataclass(frozen=True)
class Rule:
    """What one config key may hold: a kind and, for numbers, a closed range [lo, hi]."""

    kind: str  # int | float | bool | str | choice | list | custom
    lo: float | None = None
    hi: float | None = None
    null: bool = False  # null (None) allowed
    choices: tuple[str, ...] = ()
    check: Callable[[str, Any], None] | None = None  # custom: raises UserError
    hint: str = ""


def _fail_key(key: str, what: str, value: Any, hint: str = "") -> NoReturn:
    shown = repr(value) if len(repr(value)) <= 60 else repr(value)[:57] + "..."
    raise UserError(f"{key}={shown} {what}" + (f"; {hint}" if hint else ""))


def _fmt(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def check_value(key: str, rule: Rule, v: Any) -> None:
    """Raise UserError if `v` breaks `rule` (the message names `key`)."""
    if v is None:
        if rule.null:
            return
        _fail_key(key, "must be set (it is null or missing)", v, rule.hint)
    k = rule.kind
    rng = ""
    if rule.lo is not None and rule.hi is not None:
        rng = f" in [{_fmt(rule.lo)}, {_fmt(rule.hi)}]"
    elif rule.lo is not None:
        rng = f" >= {_fmt(rule.lo)}"
    if k == "int":
        if not isinstance(v, int) or isinstance(v, bool):
            _fail_key(key, f"must be a whole number{rng}", v, rule.hint)
    elif k == "float":
        if not _is_number(v) or not math.isfinite(v):
            _fail_key(key, f"must be a finite number{rng}", v, rule.hint)
    elif k == "bool":
        if not isinstance(v, bool):
            _fail_key(key, "must be true or false", v, rule.hint)
    elif k == "str":
        if not isinstance(v, str) or not v.strip():
            _fail_key(key, "must be a non-empty string", v, rule.hint)
    elif k == "choice":
        if v not in rule.choices:
            _fail_key(key, f"must be one of {', '.join(rule.choices)}", v, rule.hint)
    if k in ("int", "float") and ((rule.lo is not None and v < rule.lo)
                                  or (rule.hi is not None and v > rule.hi)):
        what = "a whole number" if k == "int" else "a number"
        _fail_key(key, f"must be {what}{rng}", v, rule.hint)
    if rule.check is not None:
        rule.check(key, v)


def _xy(key: str, v: Any, positive: bool = False) -> None:
    if (not isinstance(v, list | tuple) or len(v) != 2
            or not all(_is_number(c) and math.isfinite(c) for c in v)):
        _fail_key(key, "must be a pair of finite numbers [x, y]", v)
    if positive and not all(0 < c <= 10 for c in v):
        _fail_key(key, "must be a pair of half-sizes in (0, 10] m", v)


def _fields(key: str, v: Any, allowed: dict[str, Rule | Callable[[str, Any], None]],
            required: tuple[str, ...]) -> None:
    if not isinstance(v, dict):
        _fail_key(key, f"must be a mapping with keys {', '.join(allowed)}", v)
    for name in required:
        if name not in v:
            _fail_key(key, f"lacks {name!r}", v)
    for name, val in v.items():
        sub = f"{key}.{name}"
        rule = allowed.get(name)
        if rule is None:
            _fail_key(sub, f"is not a known key (use {', '.join(allowed)})", val)
        elif isinstance(rule, Rule):
            check_value(sub, rule, val)
        else:
            rule(sub, val)


_LENGTH = Rule("float", 0.0, 10.0)


def _obstacles(key: str, v: Any) -> None:
    if not isinstance(v, list) or len(v) > 1000:
        _fail_key(key, "must be a list (at most 1000) of {shape: box|cylinder, pos: [x, y], ...}",
                  v)
    for i, ob in enumerate(v):
        where = f"{key}[{i}]"
        shape = ob.get("shape") if isinstance(ob, dict) else None
        if shape == "box":
            _fields(where, ob, {"shape": Rule("str"), "pos": _xy,
                                "size": lambda k, s: _xy(k, s, positive=True),
                                "yaw": Rule("float", -360.0, 360.0)}, ("pos", "size"))
        elif shape == "cylinder":
            _fields(where, ob, {"shape": Rule("str"), "pos": _xy,
                                "radius": Rule("float", 1e-4, 10.0)}, ("pos", "radius"))
        else:
            _fail_key(f"{where}.shape", "must be box or cylinder", shape)


def _lamps(key: str, v: Any) -> None:
    if not isinstance(v, list) or len(v) > 8:
        _fail_key(key, "must be a list (at most 8) of {pos: [x, y], height: H}", v)
    for i, lamp in enumerate(v):
        _fields(f"{key}[{i}]", lamp, {"pos": _xy, "height": Rule("float", 0.0, 1.0)}, ("pos",))


def _lamp_motion(key: str, v: Any) -> None:
    _fields(key, v, {"radius": Rule("float", 0.0, 10.0), "period": Rule("float", 1e-3, 1e6)},
            ("radius", "period"))


def _inputs(key: str, v: Any) -> None:
    if (not isinstance(v, list) or not v or len(set(v)) != len(v)
            or any(g not in INPUT_GROUPS for g in v) or "proximity" not in v):
        _fail_key(key, "must be [proximity] or [proximity, light], optionally with constant "
                  "(e.g. [proximity, constant])", v)


#: The obstacle task's per-step fitness variants (episode.ObstacleFitness computes them)
OBSTACLE_FITNESS = ("f1", "straight", "fm")

#: The fitness keys of each experiment: F2's weights (light), F1's variants (obstacle).
FITNESS_KEYS = {"light": ("alpha", "beta", "gamma", "forward_only", "function"),
                "obstacle": ("variant", "beta", "window", "function")}


def _fitness(key: str, v: Any) -> None:
    weights: dict[str, Rule | Callable[[str, Any], None]] = {
        n: Rule("float", -1e6, 1e6) for n in ("alpha", "beta", "gamma")}
    _fields(key, v, {**weights, "forward_only": Rule("bool"), "function": Rule("str", null=True),
                     "variant": Rule("choice", choices=OBSTACLE_FITNESS),
                     "window": Rule("int", 1, 1000, hint="control steps")}, ())


def check_fitness_keys(experiment: str, fitness: dict[str, Any] | None) -> None:
    """A fitness key of the other experiment would be ignored: refuse it."""
    allowed = FITNESS_KEYS.get(experiment, ())
    bad = [k for k in (fitness or {}) if k not in allowed]
    if bad:
        raise UserError(f"fitness.{bad[0]} is not a setting of the {experiment} experiment "
                        f"(its fitness keys: {', '.join(allowed)}); remove it")


def _ir(key: str, v: Any) -> None:
    from .sensors import MEASURED_IR_DEFAULTS

    if v is None:
        return
    _fields(key, v, {n: Rule("float", 0.0, 1e4) for n in MEASURED_IR_DEFAULTS}, ())


def _variation(key: str, v: Any) -> None:
    from .ens3.variation import VariationParams

    params = VariationParams.from_mapping(v, key)
    if params.max_hidden > MAX_HIDDEN:
        _fail_key(f"{key}.max_hidden", f"must be at most {MAX_HIDDEN}", params.max_hidden)
    for name in ("weight_bound", "bias_bound", "new_weight", "sigma_weight", "sigma_bias"):
        if getattr(params, name) > 1e6:
            _fail_key(f"{key}.{name}", "must be at most 1e6 (genome files allow |w| <= 1e6)",
                      getattr(params, name))


def _schedule(key: str, v: Any) -> None:
    from .ens3.algorithm import SCHEDULE_EXAMPLE, parse_schedule

    if v is not None and not isinstance(v, list | dict):
        _fail_key(key, f"must be a list like {SCHEDULE_EXAMPLE}", v)
    for start in parse_schedule(v):
        if start > MAX_GENERATIONS:
            _fail_key(key, f"names generation {start}, beyond {MAX_GENERATIONS}", v)


SCHEMA: dict[str, Rule] = {
    "task": Rule("str"),
    "experiment": Rule("choice", choices=EXPERIMENTS),
    "inputs": Rule("custom", check=_inputs),
    "seed": Rule("int", 0, MAX_SEED),
    "population": Rule("int", 2, MAX_POPULATION),
    "generations": Rule("int", 1, MAX_GENERATIONS),
    "steps": Rule("int", 1, MAX_STEPS),
    "workers": Rule("int", 0, None, hint="0 = one per core"),
    "evaluator": Rule("choice", choices=("pool", "ray")),
    "ray_address": Rule("str", null=True),
    "out": Rule("str", null=True),
    "terminate_on_collision": Rule("bool"),
    "episodes": Rule("int", 1, MAX_EPISODES, hint="1 = the paper's one episode"),
    "episodes_aggregate": Rule("choice", choices=("mean", "min", "median")),
    "validation.episodes": Rule("int", 0, MAX_VALIDATION, hint="0 = off"),
    "validation.top": Rule("int", 1, MAX_POPULATION),
    "log.rrd": Rule("bool"),
    "log.spawn": Rule("bool"),
    "log.connect": Rule("str", null=True),
    "log.replay_every": Rule("int", 0, MAX_GENERATIONS, hint="0 = never"),
    "log.replay_stride": Rule("int", 1, 1000, hint="1 = every control step"),
    "robot.control_period": Rule("float", 1e-4, 10.0),
    "robot.physics_timestep": Rule("float", 1e-5, 1.0),
    "robot.max_speed": Rule("float", 1e-3, 127.0),
    "robot.quantize_speed": Rule("bool"),
    "robot.noise.proximity": Rule("float", 0.0, 1.0),
    "robot.noise.proximity_floor": Rule("float", 0.0, 1023.0),
    "robot.noise.light": Rule("float", 0.0, 1.0),
    "robot.noise.motor": Rule("float", 0.0, 0.99, hint="0.1 = the paper's +-10 % per wheel"),
    "robot.latency_steps": Rule("int", 0, 100, hint="control periods; 0 = none"),
    "robot.ir_model": Rule("choice", choices=("measured", "roadnarrows", "ksim")),
    "robot.ir": Rule("custom", null=True, check=_ir),
    "selection.method": Rule("choice", choices=("rank", "nerd_poisson")),
    "selection.pressure": Rule("float", 0.0, 1000.0),
    "costs.neuron": Rule("float", 0.0, 1e6),
    "costs.synapse": Rule("float", 0.0, 1e6),
    "variation": Rule("custom", check=_variation),
    "schedule": Rule("custom", null=True, check=_schedule),
    "fitness": Rule("custom", null=True, check=_fitness),
    "arena.size": Rule("float", 0.1, 20.0),
    "arena.wall_height": Rule("float", 1e-3, 1.0),
    "arena.wall_thickness": Rule("float", 1e-3, 1.0),
    "arena.obstacles": Rule("custom", null=True, check=_obstacles),
    "arena.lamps": Rule("custom", null=True, check=_lamps),
    "arena.lamp_motion": Rule("custom", null=True, check=_lamp_motion),
    "arena.min_lamp_distance": Rule("float", 0.0, 20.0),
}
#: Keys a task may leave out (they have a default in the code).
OPTIONAL = {"ray_address", "out", "terminate_on_collision", "fitness", "schedule",
            # the evaluation protocol (issue 23): a run saved before it is the paper's
            "episodes", "episodes_aggregate", "validation.episodes", "validation.top",
            # keys added with issue 11/12: a run saved before them has none (config.py
            # _robot_keys gives such a run its old world back)
            "robot.noise.motor", "robot.latency_steps", "robot.ir_model", "robot.ir",
            "selection.method", "log.replay_stride",
            "arena.wall_height", "arena.wall_thickness", "arena.obstacles", "arena.lamps",
            "arena.lamp_motion", "arena.min_lamp_distance", "arena.size"}


def _leaves(d: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict) and path not in SCHEMA and v:
            out.update(_leaves(v, path + "."))
        else:
            out[path] = v
    return out


def _get(cfg: dict, path: str) -> tuple[bool, Any]:
    node: Any = cfg
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


@lru_cache(maxsize=1)
def _default_leaves() -> dict[str, Any]:
    """Keys of tasks/_defaults.yaml and their defaults (keys the table does not list are
    checked against their default's type)."""
    from .defaults import _tree

    return _leaves(_tree())


def _same_kind(key: str, v: Any, default: Any) -> None:
    if default is None or v is None:
        return
    if isinstance(default, bool):
        check_value(key, Rule("bool"), v)
    elif isinstance(default, int | float):
        check_value(key, Rule("float"), v)
    elif isinstance(default, str) and not isinstance(v, str):
        _fail_key(key, "must be a string", v)


def did_you_mean(key: str) -> str:
    """The fix for a misspelt key: the closest known keys (difflib), else the pointer to
    --help."""
    import difflib

    known = sorted(set(SCHEMA) | set(_default_leaves()))
    close = difflib.get_close_matches(str(key)[:200], known, n=2, cutoff=0.75)
    if close:
        return "did you mean " + " or ".join(close) + "? (see --help for the keys)"
    return "check the spelling (see --help for the keys)"


def validate_config(cfg: Any, where: str = "config") -> dict[str, Any]:
    """Check a whole run config against SCHEMA; return it, or raise one-line UserError."""
    if not isinstance(cfg, dict) or not cfg:
        kind = "empty" if not cfg else f"a {type(cfg).__name__}"
        raise UserError(f"{where} is {kind}, not a mapping of keys; start from one of "
                        "tasks/*.yaml")
    for key, rule in SCHEMA.items():
        present, v = _get(cfg, key)
        if not present:
            if key in OPTIONAL:
                continue
            raise UserError(f"{where} lacks the key {key!r}; add it (see --help for the "
                            "defaults)")
        check_value(key, rule, v)
    defaults = _default_leaves()
    for key, v in _leaves(cfg).items():
        if key in SCHEMA:
            continue
        if key not in defaults:
            raise UserError(f"{where}: unknown key {key!r} (it would be ignored); remove it or "
                            f"{did_you_mean(key)}")
        _same_kind(key, v, defaults[key])
    if cfg["workers"] > max_workers():
        raise UserError(f"workers={cfg['workers']} is more than {max_workers()} "
                        f"({WORKERS_PER_CORE} per core on this machine); use workers=0 "
                        "(one per core)")
    if cfg["experiment"] == "light":
        missing = {"alpha", "beta", "gamma"} - set(cfg.get("fitness") or {})
        if missing:
            raise UserError(f"light fitness needs {sorted(missing)}; add fitness.NAME=VALUE")
    check_fitness_keys(cfg["experiment"], cfg.get("fitness"))
    _check_start_room(cfg["arena"])
    check_world(cfg["experiment"], cfg["inputs"], cfg["arena"])
    return cfg


def check_world(experiment: str, inputs: list[str], arena: dict[str, Any]) -> None:
    """A world that makes sense for its experiment: a lamp for light seeking and for light
    inputs, every lamp and obstacle centre inside the walls (a moving lamp's whole circle)."""
    lay = ArenaLayout.from_config(arena)
    half = lay.half
    if experiment == "light" and not lay.lamps:
        raise UserError("a light experiment needs a lamp; add arena.lamps=[{pos: [0, 0]}] or "
                        "use task=obstacle")
    if "light" in inputs and not lay.lamps:
        raise UserError("inputs include light but the arena has no lamp (every light sensor "
                        "would read the dark); add a lamp or use inputs=[proximity]")
    for i, ob in enumerate(lay.obstacles):
        if not (abs(ob.pos[0]) < half and abs(ob.pos[1]) < half):
            raise UserError(f"arena.obstacles[{i}] at {list(ob.pos)} lies outside the walls "
                            f"(|x|, |y| < {half:g} m); move it inside")
    for i, lamp in enumerate(lay.lamps):
        if lay.lamp_motion is not None and i == 0:  # it circles the centre at that radius
            r = lay.lamp_motion.radius
            if not r < half:
                raise UserError(f"arena.lamp_motion.radius={r:g} takes lamp 0 outside the walls "
                                f"(the circle must stay within {half:g} m of the centre)")
            continue
        if not (abs(lamp.pos[0]) < half and abs(lamp.pos[1]) < half):
            raise UserError(f"arena.lamps[{i}] at {list(lamp.pos)} lies outside the walls "
                            f"(|x|, |y| < {half:g} m); move it inside")


def _check_start_room(arena: dict[str, Any]) -> None:
    """Refuse an arena with no collision-free start pose (sampling would fail in a worker)."""
    import numpy as np

    from .robot import dimensions

    lay = ArenaLayout.from_config(arena)
    radius = dimensions().body_radius
    half = lay.half
    g = np.linspace(-half, half, 101)
    xy = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    ok = lay.clearance_many(xy) >= radius + 0.03 + 0.5 * (g[1] - g[0])
    for i in range(len(lay.lamps)):
        p = lay.lamp_position(i, 0.0)
        ok &= np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1]) >= lay.min_lamp_distance
    if not ok.any():
        raise UserError(f"arena.size={2 * half:g} with its obstacles and lamps leaves no room "
                        f"for the robot (radius {radius} m plus 3 cm); enlarge the arena "
                        "or remove obstacles")
