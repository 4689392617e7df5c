"""Progress bars: inside a generation on a terminal (forced here with ENS3_MJ_PROGRESS=1),
none when the output is piped, and the run's history the same either way."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ens3_mj import progress


def _evolve(tmp_path, name: str, workers: int, env: dict[str, str]) -> tuple[str, str]:
    out = tmp_path / name
    proc = subprocess.run([sys.executable, "-m", "ens3_mj.evolve", "task=obstacle",
                           "generations=2", "population=6", "steps=60", "log=none",
                           f"workers={workers}", f"out={out}"],
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, **env})
    assert proc.returncode == 0, proc.stderr[-1500:]
    return proc.stderr, (out / "history.csv").read_text()


@pytest.mark.parametrize("workers", [1, 2])
def test_generation_bar_on_a_terminal_and_none_when_piped(tmp_path, workers):
    shown, hist_bar = _evolve(tmp_path, "bar", workers, {"ENS3_MJ_PROGRESS": "1"})
    assert "generation 0" in shown and "episodes" in shown and "/6 [" in shown
    piped, hist_plain = _evolve(tmp_path, "plain", workers, {"ENS3_MJ_PROGRESS": ""})
    assert "episodes" not in piped and "%|" not in piped  # stdout/stderr are pipes here
    assert hist_bar == hist_plain


def test_track_yields_everything_silently_off_a_terminal(monkeypatch):
    monkeypatch.setenv("ENS3_MJ_PROGRESS", "0")
    assert not progress.enabled()
    assert list(progress.track(range(5), "x")) == [0, 1, 2, 3, 4]
