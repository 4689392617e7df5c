"""`python -m ens3_mj.reproduce [seeds=3] [claims=1,2] [runs=DIR] [quick=false] [evolve_steps=N]`

Runs the paper's experiments (or reuses finished run directories under `runs=`), measures each
claim of the paper with a number over every seed, and writes REPRODUCTION.md and the figures
(docs/repro/*.png). `quick=true` runs a small version of everything (pipeline check only: its
numbers say nothing about the paper) into runs=runs/repro-quick and REPRODUCTION-quick.md.

One job per module: `runs` (the scale and the run folders it evolves or reuses), `claims` (the
registry of claims and their measures), `report` (REPRODUCTION.md, results.json, the figures)
and `command` (the key=value command); their public names are importable from here.
"""

from .claims import (
    CLAIMS,
    CURVE_POINTS,
    HORIZONS,
    QUICK_HORIZONS,
    Claim,
    claim_1,
    claim_2,
    claim_3,
    claim_4,
    claim_5,
    claim_6,
    claim_7,
    evaluate_starts,
    median,
    spec_steps,
)
from .command import KEYS, main, parse
from .report import coverage_figure, fig_coverage, figures, fmt, table, write_report
from .runs import (
    FULL,
    QUICK,
    Settings,
    ensure_run,
    gen_genome,
    light_best,
    run_dir,
    run_steps,
    run_wall_seconds,
)

__all__ = [
    "CLAIMS", "CURVE_POINTS", "FULL", "HORIZONS", "KEYS", "QUICK", "QUICK_HORIZONS", "Claim",
    "Settings", "claim_1", "claim_2", "claim_3", "claim_4", "claim_5", "claim_6", "claim_7",
    "coverage_figure", "ensure_run", "evaluate_starts", "fig_coverage", "figures", "fmt",
    "gen_genome", "light_best", "main", "median", "parse", "run_dir", "run_steps",
    "run_wall_seconds", "spec_steps", "table", "write_report",
]
