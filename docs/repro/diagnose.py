"""The two diagnostics behind docs/repro/discussion.md (issue 12), kept so the figures there
can be measured again: `python docs/repro/diagnose.py circling RUN...` (path, displacement and
mean motor outputs of each last best over one 5000-step rollout from episode seeds 7 and 8)
and `python docs/repro/diagnose.py two_lamps RUN...` (which lamp the last best reaches first
from claim 4's 20 two-lamp starts: the one in front, the nearest, or the nearest behind)."""

from __future__ import annotations

import sys

import numpy as np

from ens3_mj.analysis import front_lamp, lamp_approach
from ens3_mj.config import TaskSpec
from ens3_mj.evaluation import Rollout
from ens3_mj.reproduce import spec_steps
from ens3_mj.rundir import RunDir


def circling(run: str) -> None:
    rd = RunDir(run)
    genome = rd.genome(rd.generations()[-1])
    spec = TaskSpec.from_config(rd.load_config())
    for seed in (7, 8):
        r = Rollout(spec).run(genome, seed, trace=True)
        p, m = np.asarray(r.trace["pose"]), np.asarray(r.trace["motors"])
        path = np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1).sum()
        box = p[:, :2].max(0) - p[:, :2].min(0)
        print(f"{run} seed {seed}: steps {len(p) - 1} F1 {r.fitness:.0f} path {path:.2f} m "
              f"net {np.linalg.norm(p[-1, :2] - p[0, :2]):.2f} m box {box.round(3)} m "
              f"mean motors {m.mean(0).round(2)}")


def two_lamps(run: str) -> None:
    rd = RunDir(run)
    genome = rd.genome(rd.generations()[-1])
    spec = spec_steps("light_two", 5000)
    two = lamp_approach(genome, spec, 20, seed=3000)
    front = nearest = rear = 0
    rollouts = Rollout(spec).run_starts(genome, [a.seed for a in two], trace=True)
    for a, r in zip(two, rollouts, strict=True):
        lamps, (x, y, yaw) = r.trace["lamps"][0], r.trace["pose"][0]
        nearest += a.first_lamp == int(np.argmin(np.hypot(lamps[:, 0] - x, lamps[:, 1] - y)))
        behind = front_lamp((x, y, yaw + np.pi), lamps)
        rear += behind >= 0 and a.first_lamp == behind
        front += a.front_lamp >= 0 and a.first_lamp == a.front_lamp
    print(f"{run}: of {len(two)} starts ({sum(a.front_lamp >= 0 for a in two)} with a lamp in "
          f"front) first reached: the front lamp {front}, the nearest {nearest}, the nearest "
          f"behind {rear}; backwards share {np.median([a.backwards for a in two]):.2f}")


if __name__ == "__main__":
    what, runs = sys.argv[1], sys.argv[2:]
    for run in runs:
        {"circling": circling, "two_lamps": two_lamps}[what](run)
