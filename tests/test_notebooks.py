"""The notebooks run top to bottom on a small real run (nbclient)."""

from __future__ import annotations

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from ens3_mj.evolve import main as evolve

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("nb")
    out = {}
    for task in ("obstacle", "light"):
        out[task] = base / task
        assert evolve([f"task={task}", "generations=3", "population=6", "steps=100",
                       "workers=1", "log=none", f"out={out[task]}"]) == 0
    return out


@pytest.mark.parametrize("name, env", [("obstacle_figures.ipynb", "ENS3_OBSTACLE_RUNS"),
                                       ("light_figures.ipynb", "ENS3_LIGHT_RUNS")])
def test_notebook_runs(runs, name, env, monkeypatch):
    nb = nbformat.read(ROOT / "notebooks" / name, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")  # stored clean
    task = "obstacle" if "obstacle" in name else "light"
    monkeypatch.setenv(env, str(runs[task]))
    monkeypatch.setenv("ENS3_STEPS", "150")
    monkeypatch.setenv("PYTHONPATH", str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    client = NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": os.getcwd()}})
    client.execute()
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert len(images) >= 3
