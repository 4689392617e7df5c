"""models/, tasks/ and data/ ship in the wheel: the package works installed, from any folder."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_carries_models_and_tasks(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
                    str(tmp_path), str(ROOT)], check=True, capture_output=True, timeout=300)
    wheel = next(tmp_path.glob("ens3_mj-*.whl"))
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    assert (site / "ens3_mj/_data/models/khepera.xml").is_file()
    assert (site / "ens3_mj/references/wall_follower.json").is_file()
    assert (site / "ens3_mj/_data/tasks/_study.yaml").is_file()
    assert (site / "ens3_mj/_data/data/khepera2_ir_measured.json").is_file()
    assert (site / "ens3_mj/_bench/population.json").is_file()  # the bench's population
    prefix = str(site)
    code = ("import ens3_mj, ens3_mj.paths as p; "
            f"assert str(p.model_path()).startswith({prefix!r}); "
            "from ens3_mj.irdata import measured_curves; assert len(measured_curves()) == 3; "
            "env = ens3_mj.load('obstacle', seed=0); print(sorted(env.reset().observation)); "
            "from ens3_mj.analysis import reference; "
            "from ens3_mj.bench import bench_population; assert len(bench_population()[0]) == 50; "
            "print(reference('braitenberg_explorer').n_hidden)")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, env={"PYTHONPATH": str(site), "MUJOCO_GL": "disable",
                                       "PATH": "/usr/bin:/bin"}, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "['light', 'proximity']" in r.stdout
    assert r.stdout.split()[-1] == "1"  # the reference controller loads from the wheel
