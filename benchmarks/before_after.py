"""The new-world half of docs/before_after.md: the best of a run, from 10 fresh starts.

    python benchmarks/before_after.py RUN_DIR [RUN_DIR ...]

Each run's best.json is measured in the world its own config.yaml describes (a config written
before issue 11 has no ir_model/latency/motor keys and loads as the old sensors: roadnarrows IR,
no latency, no motion noise) from episode seeds 1000..1009: F1 over a 5000-step episode that
ends at contact, and coverage at 5000/20000 steps of an episode that runs on
(ens3_mj.analysis.exploration). One JSON line per run.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from ens3_mj.analysis import exploration
from ens3_mj.config import TaskSpec
from ens3_mj.ens3.genome import Genome
from ens3_mj.evolve import RunDir


def measure(folder: str) -> dict:
    run = RunDir(Path(folder))
    spec = TaskSpec.from_config(run.load_config())
    genome = Genome.load(run.path / "best.json")
    ex = exploration(genome, dataclasses.replace(spec, steps=5000), starts=10,
                     horizons=(5000, 20000))
    return {"run": folder, "ir_model": spec.robot.ir_model,
            "latency": spec.robot.latency_steps,
            "motor_noise": spec.robot.noise.get("motor", 0.0),
            "f1_5000_median": float(np.median([e.f1 for e in ex])),
            "collisions_of_10_5000": int(sum(e.collided_f1 for e in ex)),
            "coverage_5000_median": float(np.median([e.coverage[0] for e in ex])),
            "coverage_20000_median": float(np.median([e.coverage[1] for e in ex])),
            "backwards_share": [round(e.backwards, 2) for e in ex],
            "hidden": genome.n_hidden, "synapses": len(genome.synapses)}


if __name__ == "__main__":
    for d in sys.argv[1:]:
        print(json.dumps(measure(d)), flush=True)
