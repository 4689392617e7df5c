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


def last_wins(args) -> list[str]:
    """`key=value` words with a key given again replaced in place by its later value: the
    tests build a base command and override some of its keys; the commands themselves refuse
    a key given twice (tests/test_hostile_input.py)."""
    out: list[str] = []
    where: dict[str, int] = {}
    for a in args:
        key, sep, _ = str(a).partition("=")
        if sep and key in where:
            out[where[key]] = a
            continue
        if sep:
            where[key] = len(out)
        out.append(a)
    return out


def _runs_listing() -> list[str] | None:
    runs = ROOT / "runs"
    return sorted(p.name for p in runs.iterdir()) if runs.is_dir() else None


@pytest.fixture(autouse=True)
def _work_in_a_temporary_folder(tmp_path_factory, monkeypatch):
    before = _runs_listing()
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))
    yield
    assert _runs_listing() == before, f"a test changed the repository's {ROOT / 'runs'}"


def pytest_report_header(config) -> list[str]:
    """Which installed packages differ from docs/tested-versions.txt (the set the suite last
    passed with, written by .ci/fresh): a red run after a new release names its suspect."""
    from importlib import metadata

    tested = ROOT / "docs" / "tested-versions.txt"
    if not tested.is_file():
        return []
    differ = []
    for line in tested.read_text().splitlines():
        name, sep, want = line.strip().partition("==")
        if not sep:
            continue
        try:
            have = metadata.version(name)
        except metadata.PackageNotFoundError:
            have = "missing"
        if have != want:
            differ.append(f"{name} {have} (tested {want})")
    if not differ:
        return [f"packages: as in {tested.relative_to(ROOT)}"]
    return [f"packages not as in {tested.relative_to(ROOT)}: " + ", ".join(differ)]
