"""ens3-mj: ENS3 evolution of recurrent neural controllers for a Khepera in MuJoCo."""

from __future__ import annotations

import os

# ens3-mj never renders through dm_control; without a display its GLFW probe only prints a
# warning, so pick no renderer unless the user chose one (MUJOCO_GL=egl etc.).
if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "disable")

from ._version import __version__  # noqa: E402


def _check_interpreter() -> None:
    """`python -m ens3_mj.CMD` with an interpreter that lacks the dependencies (the venv not
    activated): one line naming the interpreter to use, not a ModuleNotFoundError traceback
    from deep inside. Only for commands (sys.argv[0] is "-m" while Python locates one)."""
    import sys
    from importlib.util import find_spec

    if not sys.argv or sys.argv[0] != "-m":
        return
    missing = [m for m in ("numpy", "mujoco", "dm_control", "hydra", "rerun", "serial")
               if find_spec(m) is None]
    if missing:
        print(f"error: {sys.executable} cannot import {', '.join(missing)}: run ens3-mj with "
              "the interpreter it was installed into (.venv/bin/python -m ens3_mj..., or "
              "`source .venv/bin/activate` first; install: see the README's quick start)",
              file=sys.stderr)
        raise SystemExit(2)


_check_interpreter()

__all__ = ["Controller", "controller", "load", "known_tasks", "__version__"]


def __getattr__(name: str):
    # the controller API without importing MuJoCo and Hydra at `import ens3_mj`
    if name in ("Controller", "controller"):
        from . import policy as _c

        return getattr(_c, name)
    raise AttributeError(f"module 'ens3_mj' has no attribute {name!r}")


def known_tasks() -> list[str]:
    from .config import known_tasks as _known

    return _known()


def load(task, seed: int | None = None, noise: bool = True, overrides: list[str] | None = None):
    """The task as a dm_env `composer.Environment` (observations `proximity`, `light`).

    `task` is a task name (see `known_tasks()`) or a `TaskSpec`; `seed` seeds the
    environment's random state (start poses and sensor noise of its episodes).
    """
    from .tasks import load as _load

    return _load(task, seed, noise, overrides)
