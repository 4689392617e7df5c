"""The replayer's old home, kept so that `from ens3_mj.replays import BackgroundReplays` keeps
working: it lives in `ens3_mj.evaluation.replays` (a replay is one more evaluation)."""

from __future__ import annotations

from .evaluation.replays import BackgroundReplays

__all__ = ["BackgroundReplays"]
