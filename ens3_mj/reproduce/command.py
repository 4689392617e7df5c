"""`python -m ens3_mj.reproduce [seeds=3] [claims=1,2] [runs=DIR] [quick=false] [measure=true]`

Runs the paper's experiments (or reuses finished run directories under `runs=`), measures each
claim of the paper with a number over every seed, and writes REPRODUCTION.md and the figures
(docs/repro/*.png). `quick=true` runs a small version of everything (pipeline check only: its
numbers say nothing about the paper) into runs=runs/repro-quick and REPRODUCTION-quick.md.
`measure=false` measures nothing: it rewrites the report (after an edit of docs/repro/
discussion.md, say) from the claims that results.json holds for the same finished runs.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from .. import progress
from ..cli import Key, dataclass_keys, key_table, parse_keys, print_help, settings_of, wants_help
from ..errors import UserError
from .claims import CLAIMS
from .report import coverage_figure, figures, write_report
from .runs import Settings, ensure_run, run_dir

KEYS = dataclass_keys(
    Settings,
    Key("seeds", int, help="seeds per experiment", lo=1),
    Key("claims", int, help="claims to measure, comma-separated", many=True,
        choices=tuple(CLAIMS)),
    Key("runs", Path, help="folder of the run folders (TASK-seedS); finished ones are reused",
        shown="runs/repro, quick: runs/repro-quick"),
    Key("quick", bool, help="a small version of everything (a pipeline check, not a result)"),
    Key("workers", int, help="evaluation processes per run (0 = one per core)", lo=0),
    Key("docs", Path, help="folder of the figures and results.json",
        shown="docs/repro, quick: runs/repro-quick/docs"),
    Key("report", Path, help="the report", shown="REPRODUCTION.md, quick: REPRODUCTION-quick.md"),
    Key("evolve_steps", int, help="steps per evaluation during evolution (0 = the paper's 5000)",
        lo=0),
    Key("measure", bool, help="measure the claims (false: rewrite the report from results.json "
        "of the same finished runs, nothing evolved, measured or drawn)"),
)


def parse(argv: list[str]) -> Settings:
    args = parse_keys(argv, KEYS)
    s = settings_of(Settings, args)
    s.claims = tuple(s.claims)
    if s.quick and "runs" not in args.given:
        s.runs = Path("runs/repro-quick")
    if s.quick and "report" not in args.given:
        s.report = Path("REPRODUCTION-quick.md")
        s.docs = Path("runs/repro-quick/docs") if "docs" not in args.given else s.docs
    return s


def main(argv: list[str]) -> int:
    if wants_help(argv):
        return print_help(__doc__.rstrip() + "\n\n" + key_table(KEYS), "obstacle", heading=(
            "Each experiment runs with its task's defaults (tasks/obstacle.yaml, "
            "tasks/light.yaml; see python -m ens3_mj.evolve task=light --help):"))
    s = parse(argv)
    timings: dict[str, float] = {}
    runs: dict[str, list[Path]] = {"obstacle": [], "light": []}
    needed = {t for c in s.claims for t in CLAIMS[c].needs}
    for seed in range(s.seeds):
        for task in ("obstacle", "light"):
            if task in needed:
                run, t = ensure_run(task, seed, s)
                runs[task].append(run)
                timings[f"{task} seed {seed}"] = t
    results: dict[int, dict] = {}
    cached = s.docs / "results.json"
    names = {t: [run_dir(s, t, k).as_posix() for k in range(s.seeds)]
             for t in ("obstacle", "light")}
    used = {c: [p for t in claim.needs for p in names[t]] for c, claim in CLAIMS.items()}
    if cached.is_file():  # claims measured by an earlier call on the same runs are kept
        try:
            earlier = json.loads(cached.read_text())
        except json.JSONDecodeError:
            raise UserError(f"{cached} is not valid JSON; delete it and measure every claim "
                            "again (claims=1,2,3,4,5,6,7)") from None
        for k, v in earlier.items():
            if int(k) in CLAIMS and v.get("runs") == used[int(k)]:
                results[int(k)] = v
            elif int(k) not in s.claims:
                print(f"claim {k}: measured on other runs earlier; left out (add it to claims=)",
                      file=sys.stderr)
    if not s.measure:
        missing = [c for c in s.claims if c not in results]
        if missing:
            raise UserError(f"claims {','.join(map(str, missing))} have no measurement on these "
                            f"runs in {cached}; drop measure=false to measure them")
    for c in progress.track(s.claims if s.measure else (), "measuring claims", "claims"):
        t0 = time.perf_counter()
        results[c] = {**CLAIMS[c].measure(runs, s), "runs": used[c]}
        progress.echo(f"claim {c}: {results[c]['passed']} ({time.perf_counter() - t0:.0f} s)",
                      err=True)
    s.docs.mkdir(parents=True, exist_ok=True)
    made = figures(runs["obstacle"], runs["light"], s) \
        if s.measure and runs["obstacle"] and runs["light"] else []
    made += coverage_figure(results, s) if s.measure else []
    if not made:
        made = sorted(p.name for p in s.docs.glob("fig*.png"))
    write_report(s, results, timings, made)
    print(f"wrote {s.report}", file=sys.stderr)
    return 0
