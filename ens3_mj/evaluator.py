"""The evaluation's old home, kept so that `from ens3_mj.evaluator import ...` keeps working:
everything here is re-exported from the `ens3_mj.evaluation` package (engine, single
rollouts, local, pool and Ray evaluators), where new code should import it from."""

from __future__ import annotations

from . import evaluation as _evaluation
from .evaluation import *  # noqa: F403 - the package's public names, one list of them

__all__ = list(_evaluation.__all__)
