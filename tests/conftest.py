"""Every test runs in its own empty working folder, never in the repository: whatever a test (or
a command it starts) writes by default, e.g. runs/<task>-seed<seed>, lands in a temporary folder,
and a test that touches the repository's runs/ fails."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

os.environ.setdefault("MUJOCO_GL", "disable")
# Tests send Ctrl-C (SIGINT) to the commands they start. A suite started in the background of a
# shell without job control inherits SIGINT ignored, and so would every command it starts
# (Python installs no KeyboardInterrupt handler then): give the suite the default handler,
# which the commands' exec turns back into the default action.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
# commands started by the tests run this checkout's code from their temporary folders
os.environ["PYTHONPATH"] = os.pathsep.join(
    [str(ROOT), *[p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]])


def _runs_listing() -> list[str] | None:
    runs = ROOT / "runs"
    return sorted(p.name for p in runs.iterdir()) if runs.is_dir() else None


@pytest.fixture(autouse=True)
def _work_in_a_temporary_folder(tmp_path_factory, monkeypatch):
    before = _runs_listing()
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))
    yield
    assert _runs_listing() == before, f"a test changed the repository's {ROOT / 'runs'}"
