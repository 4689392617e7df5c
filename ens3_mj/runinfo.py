"""What a run folder says about itself: its default name, provenance, the lines a run prints
and the end-of-run summary (stdout and summary.png).

Kept apart from `ens3_mj.evolve` so the run loop stays about evolution.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import platform
import secrets
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

from ._version import __version__
from .rundir import RunDir, run_name

# keys whose value is shown in the first line of a run, in this order
HEADLINE_KEYS = ("task", "seed", "population", "generations", "steps", "episodes", "workers")


# -- the default run folder -----------------------------------------------------------------

def default_out(task: str, seed: int, root: str | os.PathLike[str] = "runs") -> Path:
    """runs/<task>-seed<seed>, or the first free -2, -3, ... when that exists.

    A default folder is never reused: a second run (with other overrides or the same) gets a
    new name, so no run continues or overwrites another silently; resume= names a run.
    """
    base = Path(root) / run_name(task, seed)
    if not base.exists():
        return base
    n = 2
    while (p := base.with_name(f"{base.name}-{n}")).exists():
        n += 1
    return p


def claim_default_out(task: str, seed: int, root: str | os.PathLike[str] = "runs") -> Path:
    """Create and return the default folder (`default_out`); mkdir is atomic, so a run started
    at the same moment gets the next name instead of sharing the folder."""
    Path(root).mkdir(parents=True, exist_ok=True)
    while True:
        path = default_out(task, seed, root)
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue


# -- provenance -------------------------------------------------------------------------------

def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def git_commit(where: Path | None = None) -> str | None:
    """The commit of the source tree ens3_mj runs from (with '+dirty' for local changes), or
    None outside a git checkout (an installed wheel)."""
    src = where or Path(__file__).resolve().parent.parent
    if not (src / ".git").exists():
        return None
    try:
        head = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(src), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def new_run_id(out: Path) -> str:
    """A run's id: folder name, UTC start time and 6 random hex digits (unique across copies)."""
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    return f"{Path(out).name}-{stamp}-{secrets.token_hex(3)}"


def provenance(run_id: str, argv: list[str] | None = None) -> dict[str, Any]:
    """Where a run came from: versions, commit, command line, date, host."""
    import mujoco
    import numpy

    args = sys.argv[1:] if argv is None else argv
    return {
        "run_id": run_id,
        "ens3_mj": __version__,
        "git_commit": git_commit(),
        "command": shlex.join([_shown_path(sys.executable, Path.cwd()), "-m",
                               "ens3_mj.evolve", *args]),
        "cwd": _shown_cwd(),
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "host": platform.node(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "dm_control": _version("dm-control"),
        "numpy": numpy.__version__,
        "rerun_sdk": _version("rerun-sdk"),
    }


def _shown_path(path: str, base: Path) -> str:
    """`path` relative to `base` when it lies inside it (`.venv/bin/python`), else with the
    home folder as ~: a committed run folder names no machine's absolute paths."""
    p = Path(path)
    try:
        return p.relative_to(base).as_posix()
    except ValueError:
        home = Path.home()
        return ("~/" + p.relative_to(home).as_posix()) if p.is_relative_to(home) else str(p)


def _shown_cwd() -> str:
    """The working folder relative to the repository (`.` at its root), or as `_shown_path`."""
    from .paths import repo_root

    cwd = Path.cwd()
    repo = repo_root()
    if repo is not None and cwd.resolve().is_relative_to(repo):
        return cwd.resolve().relative_to(repo).as_posix() or "."
    return _shown_path(str(cwd), Path("/nonexistent"))


def resumed_entry(argv: list[str] | None = None) -> dict[str, Any]:
    """One resume session: when, where and with what it ran."""
    p = provenance("", argv)
    return {k: p[k] for k in ("date", "host", "command", "ens3_mj", "git_commit")}


# -- what the run prints ---------------------------------------------------------------------

def cores() -> int:
    """The cores this process may use: what workers=0 uses (as evaluator.default_workers,
    without importing the evaluator, so the first line comes out quickly)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def headline(cfg: dict[str, Any], out: Path, overrides: list[str], resumed_at: int | None,
             workers: int) -> str:
    """The first line of a run: the folder and the config it runs."""
    parts = [f"{k}={cfg[k]}" for k in HEADLINE_KEYS
             if k in cfg and not (k == "episodes" and cfg[k] == 1)]  # K shown when not 1
    if cfg.get("workers") == 0:
        parts[-1] = f"workers=0 ({workers} cores)"
    over = " ".join(overrides) if overrides else "none"
    what = f"resuming {out} at generation {resumed_at}" if resumed_at is not None else (
        f"run folder {out}")
    return f"ens3-mj evolve: {what}  |  {' '.join(parts)}  |  overrides: {over}"


def fmt_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    m, s = divmod(s, 60)
    if m < 60:
        return f"{m}m{s:02d}s"
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m"


def progress_line(row: dict[str, Any], generations: int, evals_per_s: float, eta_s: float,
                  ) -> str:
    """`gen 2 (3/50)  best 123.4  mean 56.7  pop 49  net best 2 hidden / 7 synapses  eval/s
    8.1  ETA 4m10s`: the generation numbered as in history.csv and genomes/gen_NNNN.json (from
    0), then how many of the run's generations are done."""
    g = int(row["generation"])
    w = len(str(generations))
    return (f"gen {g:>{w}} ({g + 1:>{w}}/{generations})  "
            f"best {float(row['best_fitness']):.1f}  mean {float(row['mean_fitness']):.1f}  "
            f"pop {row['population']}  net best {row['best_hidden']} hidden / "
            f"{row['best_synapses']} synapses  "
            + (f"val {float(row['val_fitness']):.1f}  " if row.get("val_fitness") not in
               (None, "") else "")
            + f"eval/s {evals_per_s:.1f}  ETA {fmt_duration(eta_s)}")


def _shown(path: Path) -> str:
    """A path as the user can type it from here: relative when below the current folder."""
    p = Path(path)
    if p.is_absolute():
        try:
            p = p.relative_to(Path.cwd())
        except ValueError:
            pass
    return shlex.quote(str(p))


def tool(name: str) -> str:
    """How to call a tool of this environment: this Python, or the binary beside it (the
    venv's `rerun`), relative to the current folder when it lies below it."""
    exe = Path(sys.executable)
    if name != "python":
        exe = exe.parent / name
        if not exe.exists():
            return name
    return _shown(exe)


def summary_text(cfg: dict[str, Any], out: Path, best: dict[str, Any], history: list[dict],
                 wall_s: float, recording: Path | None, plot_note: str) -> str:
    """The end-of-run summary: best, where everything is, what to run next."""
    run = _shown(out)
    py = tool("python")
    g = int(best["generation"])
    rd = RunDir(out)
    row = next((r for r in history if int(r["generation"]) == g), None)
    size = f" ({row['best_hidden']} hidden / {row['best_synapses']} synapses)" if row else ""
    if "validation_episodes" in best:
        won = (f"winner {_shown(rd.best_file)}: validation score {float(best['fitness']):.1f} "
               f"(mean of {best['validation_episodes']} fixed episodes; training score "
               f"{float(best['training_fitness']):.1f}) from generation {g}{size}; "
               f"{_shown(rd.best_train_file)}: the highest training score")
    else:
        won = (f"best fitness {float(best['fitness']):.1f} from generation {g}{size}, numbered "
               f"as in history.csv: {_shown(rd.best_file)} = "
               f"{rd.genome_file(g).relative_to(rd.path)}")
    lines = [
        f"done: {len(history)} generations of task={cfg['task']} seed={cfg['seed']} in "
        f"{fmt_duration(wall_s)} (this session)",
        won,
        f"run folder {run}: config.yaml, history.csv, genomes/, best.json, {plot_note}",
        "next:",
    ]
    if recording is not None:
        shown = _shown(recording)
        if recording.name != "recording.rrd":  # a resume's part: the parts are one recording
            shown = _shown(recording.parent / "recording") + "*.rrd"  # (docs/rerun.md)
        lines.append(f"  open the recording:   {tool('rerun')} {shown}")
    from .config import known_tasks

    task = cfg["task"] if cfg["task"] in known_tasks() else f"PATH/TO/{cfg['task']}.yaml"
    lines += [
        f"  replay the best:      {py} -m ens3_mj.replay {run} starts=5",
        f"  check on a (virtual) Khepera: {py} -m ens3_mj.transfer check "
        f"genome={_shown(rd.best_file)} task={task} port=virtual",
    ]
    return "\n".join(lines)


def summary_png(run_dir: Path) -> tuple[Path | None, str]:
    """RUN_DIR/summary.png from history.csv: best / mean fitness and network size per
    generation. Returns (path or None, a note for the summary)."""
    try:  # a bare Figure: no pyplot, so the caller's matplotlib backend stays as it was
        from matplotlib.figure import Figure
    except ImportError:
        return None, ("no summary.png (matplotlib is missing: pip install 'matplotlib>=3.8', "
                      "a dependency of ens3-mj)")
    h = RunDir(run_dir).columns()
    if not h:
        return None, "no summary.png (no finished generation)"
    gen = h["generation"]  # numbered as in history.csv and genomes/gen_NNNN.json
    fig = Figure(figsize=(7, 6))
    a, b = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    a.plot(gen, h["best_fitness"], lw=1.5, label="best")
    a.plot(gen, h["mean_fitness"], lw=1, label="mean")
    a.plot(gen, h["median_fitness"], lw=1, ls="--", label="median")
    val = h.get("val_fitness")
    if val is not None and not all(math.isnan(v) for v in val):
        a.plot(gen, val, lw=1.5, ls=":", label="validation score of the pick")
    a.set(ylabel="fitness", title=f"{Path(run_dir).name}: fitness per generation")
    a.legend(fontsize=8)
    b.plot(gen, h["best_hidden"], lw=1.5, label="hidden neurons of the best")
    b.plot(gen, h["best_synapses"], lw=1.5, label="synapses of the best")
    b.plot(gen, h["mean_synapses"], lw=1, ls="--", label="synapses, population mean")
    b.set(xlabel="generation (as in history.csv)", ylabel="network size")
    from matplotlib.ticker import MaxNLocator

    b.xaxis.set_major_locator(MaxNLocator(integer=True))
    b.yaxis.set_major_locator(MaxNLocator(integer=True))
    b.legend(fontsize=8)
    fig.tight_layout()
    path = Path(run_dir) / "summary.png"
    tmp = path.with_name(".summary.png.tmp")
    fig.savefig(tmp, dpi=100, format="png")
    os.replace(tmp, path)
    return path, "summary.png (fitness and network size per generation)"


def cpu_model() -> str:
    """The CPU's model name (every figure names the machine it was measured on)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or "unknown CPU"
