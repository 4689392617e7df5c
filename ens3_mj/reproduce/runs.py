"""Run management of the reproduction: the scale (full or quick), the run folders it evolves
or reuses, and the genomes and settings read back from them."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..ens3.genome import Genome
from ..errors import UserError
from ..rundir import RunDir, run_name

FULL = {"obstacle": {"generations": 200}, "light": {"generations": 50}}
QUICK = {"obstacle": {"generations": 12, "population": 16, "steps": 600},
         "light": {"generations": 8, "population": 16, "steps": 600}}


@dataclasses.dataclass
class Settings:
    seeds: int = 3
    claims: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7)
    runs: Path = Path("runs/repro")
    quick: bool = False
    workers: int = 0
    docs: Path = Path("docs/repro")
    report: Path = Path("REPRODUCTION.md")
    evolve_steps: int = 0  # steps per evaluation during evolution; 0 = the paper's 5000
    measure: bool = True   # false: the report from results.json, no run evolved or measured

    @property
    def scale(self) -> dict[str, dict[str, int]]:
        return QUICK if self.quick else FULL

    def steps(self, task: str) -> int:
        return self.scale[task].get("steps", 5000)

    def starts(self, n: int) -> int:
        return max(2, n // 4) if self.quick else n


def ensure_run(task: str, seed: int, s: Settings) -> tuple[Path, float]:
    """The finished run directory of `task` and `seed` (evolving or resuming it if needed)."""
    from ..evolve import run as evolve

    out = run_dir(s, task, seed)
    gens = s.scale[task]["generations"]
    rd = RunDir(out)
    if rd.history_file.is_file() and len(rd.history_rows()) >= gens:
        return out, run_wall_seconds(out)
    if not s.measure:
        raise UserError(f"{out} is not a finished run ({gens} generations); measure=false only "
                        "writes the report of finished runs: drop measure=false to evolve it")
    if rd.checkpoint.is_file():
        evolve(resume=out, overrides=[f"workers={s.workers}"])
    else:
        extra = [f"{k}={v}" for k, v in s.scale[task].items()]
        if s.evolve_steps:
            extra.append(f"steps={s.evolve_steps}")
        evolve(task, [f"seed={seed}", f"out={out}", f"workers={s.workers}",
                      "log.replay_every=10", *extra])
    return out, run_wall_seconds(out)


def run_dir(s: Settings, task: str, seed: int) -> Path:
    return s.runs / run_name(task, seed)


def run_wall_seconds(run: Path) -> float:
    """Evolution wall time of a run directory (its timing.csv; resumed parts add up)."""
    return RunDir(run).wall_seconds()


def gen_genome(run: Path, generation: int) -> tuple[int, Genome]:
    """Best genome of `generation` (counted from 0, as in history.csv), or of the last
    generation when the run is shorter."""
    rd = RunDir(run)
    g = min(generation, rd.generations()[-1])
    return g, rd.genome(g)


def run_steps(run: Path) -> int:
    """Control steps per evaluation the run was evolved with (its config.yaml)."""
    return int(RunDir(run).saved_config()["steps"])



def validated(run: Path) -> tuple[int, Genome] | None:
    """The run's validated winner (best.json of a run that validated it on fixed episodes),
    or None for a run made without validation (its best.json is the luckiest episode)."""
    rd = RunDir(run)
    if not rd.best_file.is_file():
        return None
    best = rd.best()
    if best.meta.get("selected_by") != "validation":
        return None
    return int(best.meta["generation"]), best


def final_genome(run: Path) -> tuple[int, Genome]:
    """The controller a claim about the run's outcome is measured on: the validated winner,
    else the last generation's best."""
    return validated(run) or gen_genome(run, 10**9)


def light_best(run: Path, s: Settings) -> tuple[int, Genome]:
    return validated(run) or gen_genome(run, s.scale["light"]["generations"] - 1)
