"""ens3-mj: ENS3 evolution of recurrent neural controllers for a Khepera in MuJoCo."""

from __future__ import annotations

import os

# ens3-mj never renders through dm_control; without a display its GLFW probe only prints a
# warning, so pick no renderer unless the user chose one (MUJOCO_GL=egl etc.).
if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "disable")

__version__ = "0.1.0"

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
    from dm_control import composer

    from .config import load_spec
    from .tasks import make_task

    spec = load_spec(task, overrides)
    return composer.Environment(
        make_task(spec, noise=noise),
        random_state=seed,
        strip_singleton_obs_buffer_dim=True,
        recompile_mjcf_every_episode=False,
        legacy_step=False,
    )
