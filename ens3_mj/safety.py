"""What keeps a run safe: one process owns a run folder (a lock), a checkpoint is checked
field by field before a resume trusts it, and it names the config it was written under."""

from __future__ import annotations

import fcntl
import hashlib
import json
import math
import os
from collections.abc import Iterable
from dataclasses import fields
from pathlib import Path
from typing import Any

from .config import MAX_GENERATIONS, MAX_HIDDEN, MAX_POPULATION, MAX_SEED
from .errors import UserError
from .rundir import (  # the run folder owns its format
    LOCK_NAME,
    OPTIONAL_COLUMNS,
    TIMING_COLUMNS,
    HistoryRow,
)


class RunLock:
    """An exclusive flock on RUN_DIR/.lock for as long as this process runs the folder.

    The kernel drops a flock when its holder exits in any way (kill -9 included), so a dead
    run never leaves the folder stuck; the file only says which pid held it last.
    """

    def __init__(self, run_dir: Path | None = None) -> None:
        self.run_dir = run_dir
        self.fd: int | None = None

    def acquire(self, run_dir: Path | None = None, create: bool = True) -> None:
        """Take the lock of `run_dir` (creating the folder if `create`); UserError if another
        process holds it or the folder cannot be made."""
        folder = self.run_dir = Path(run_dir or self.run_dir)
        self.path = folder / LOCK_NAME
        try:
            if create:
                folder.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise UserError(f"cannot use {folder} as a run directory ({exc.strerror}); choose "
                            "another out=DIR on a writable disk") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                pid = os.read(fd, 32).decode(errors="replace").strip() or "?"
            finally:
                os.close(fd)
            raise UserError(f"{folder} is in use by another ens3-mj evolve (pid {pid}); wait "
                            "for it to finish, stop it, or choose another out=DIR") from None
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        except OSError:
            pass  # the pid is only for the message; the lock is what counts
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the last descriptor drops the flock
            self.fd = None


def config_fingerprint(cfg: dict[str, Any], ignore: Iterable[str]) -> str:
    """sha256 of the resolved config, leaving out the keys a resume may change and `out`."""
    skip = set(ignore) | {"out"}
    core = {k: v for k, v in cfg.items() if k not in skip}
    text = json.dumps(core, sort_keys=True, allow_nan=False, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def check_fingerprint(ck: dict[str, Any], fingerprint: str, config: Path,
                      resume_keys: Iterable[str]) -> None:
    """Refuse a resume whose config.yaml is not the one the checkpoint was written under. A
    checkpoint without a fingerprint is refused too: every checkpoint since the fingerprint
    existed holds one, so a missing one is an edit (deleting it let an edited config resume)."""
    fp = ck.get("config_sha256")
    if fp is None:
        raise _bad("config_sha256", "is missing (every checkpoint holds the fingerprint of its "
                                    "config.yaml)")
    if not isinstance(fp, str) or len(fp) != 64 or fp.strip("0123456789abcdef"):
        raise _bad("config_sha256", f"is {_short(fp)}, not a sha256 hex digest")
    if fp != fingerprint:
        raise UserError(f"{config} was changed after the checkpoint was written (its "
                        "fingerprint differs); restore it, and change only "
                        f"{', '.join(sorted(resume_keys))} on the command line")


# -- checkpoint fields ---------------------------------------------------------------------

def _bad(where: str, what: str) -> UserError:
    return UserError(f"checkpoint {where} {what}; the checkpoint is corrupt: restore it from a "
                     "backup or start a new run")


def _int(v: Any, where: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise _bad(where, f"is {_short(v)}, not a whole number in [{lo}, {hi}]")
    return v


def _finite(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _bad(where, f"is {_short(v)}, not a finite number")
    return float(v)


def _num_text(v: Any, where: str) -> None:
    try:
        ok = isinstance(v, str) and math.isfinite(float(v))
    except ValueError:
        ok = False
    if not ok:
        raise _bad(where, f"is {_short(v)}, not a finite number written as text")


def _list(v: Any, where: str, n: int | None = None, most: int = 10**7) -> list:
    if not isinstance(v, list):
        raise _bad(where, f"is {_short(v)}, not a list")
    if n is not None and len(v) != n:
        raise _bad(where, f"has {len(v)} entries, expected {n}")
    if len(v) > most:
        raise _bad(where, f"has {len(v)} entries, more than {most}")
    return v


def _dict(v: Any, where: str, keys: Iterable[str] = ()) -> dict:
    if not isinstance(v, dict):
        raise _bad(where, f"is {_short(v)}, not an object")
    for k in keys:
        if k not in v:
            raise _bad(where, f"lacks {k!r}")
    return v


def _short(v: Any) -> str:
    r = repr(v)
    return r if len(r) <= 40 else r[:37] + "..."


# The column types come from the history row itself (generation and episode_seed are checked
# on their own, with their own bounds); the timing columns after `generation` are numbers.
_INT_COLUMNS = tuple(f.name for f in fields(HistoryRow)
                     if f.type == "int" and f.name not in ("generation", "episode_seed"))
_NUM_COLUMNS = tuple(f.name for f in fields(HistoryRow)
                     if f.type != "int" and f.name not in OPTIONAL_COLUMNS)
_TIMING_NUM_COLUMNS = tuple(TIMING_COLUMNS[1:])


def _genome(d: Any, where: str, inputs: list[str], outputs: list[str], max_hidden: int):
    from .ens3.genome import Genome

    g = Genome.from_dict(d, f"checkpoint {where}")
    if g.inputs != inputs or g.outputs != outputs:
        raise _bad(where, f"has inputs {g.n_inputs} / outputs {g.outputs}, but the task has "
                          f"{len(inputs)} inputs and outputs {outputs}")
    if g.n_hidden > max_hidden:
        raise _bad(where, f"has {g.n_hidden} hidden neurons, more than variation.max_hidden="
                          f"{max_hidden}")
    return g


def validate_checkpoint(ck: dict[str, Any], cfg: dict[str, Any], inputs: list[str],
                        outputs: list[str], columns: list[str]) -> None:
    """Check every field of a checkpoint against the run's config; UserError on the first
    problem. A checkpoint is written after a finished generation, so generation >= 1."""
    if not isinstance(ck, dict):
        raise _bad("file", f"holds {_short(ck)}, not a JSON object")
    max_hidden = min(int(cfg["variation"]["max_hidden"]), MAX_HIDDEN)
    most = 4 * MAX_POPULATION + 10
    gen = _int(ck.get("generation"), "generation", 1, MAX_GENERATIONS)
    history = _list(ck.get("history"), "history", gen)
    for k, row in enumerate(history):
        row = _dict(row, f"history[{k}]", columns)
        if row["generation"] != k:
            raise _bad(f"history[{k}].generation", f"is {_short(row['generation'])}, not {k}")
        _int(row["episode_seed"], f"history[{k}].episode_seed", 0, 2**31)
        for c in _INT_COLUMNS:
            _int(row[c], f"history[{k}].{c}", 0, 10**9)
        for c in _NUM_COLUMNS:
            _num_text(row[c], f"history[{k}].{c}")
        for c in OPTIONAL_COLUMNS:
            if row.get(c) not in (None, ""):
                _num_text(row[c], f"history[{k}].{c}")
    timing = _list(ck.get("timing", []), "timing")
    if timing:
        _list(timing, "timing", gen)
        for k, row in enumerate(timing):
            row = _dict(row, f"timing[{k}]", TIMING_COLUMNS)
            for c in _TIMING_NUM_COLUMNS:
                _num_text(row[c], f"timing[{k}].{c}")
    for name in ("best", "best_train"):
        if name == "best_train" and name not in ck:
            continue  # validation off, or a run made before it
        best = _dict(ck.get(name), name, ("generation", "fitness", "genome"))
        _int(best["generation"], f"{name}.generation", 0, gen - 1)
        _finite(best["fitness"], f"{name}.fitness")
        _genome(best["genome"], f"{name}.genome", inputs, outputs, max_hidden)
    # the bests are the history's maxima (a best.fitness of 1e308 would stay the best forever)
    column = {"best_train": "best_fitness",
              "best": "val_fitness" if "best_train" in ck else "best_fitness"}
    for name, col in column.items():
        if name not in ck:
            continue
        values = [float(r[col]) for r in history if r.get(col) not in (None, "")]
        if values and float(ck[name]["fitness"]) != max(values):
            raise _bad(f"{name}.fitness", f"is {_short(ck[name]['fitness'])}, but the highest "
                                         f"{col} in its history is {max(values)!r}")
    if (cfg.get("algorithm") or "ens3") != "ens3":
        return  # NEAT / CMA-ES states: their from_state_dict checks format, version and fields
    state = _dict(ck.get("state"), "state", ("generation", "seed", "inputs", "outputs", "config",
                                              "rng", "population", "pending"))
    if _int(state["generation"], "state.generation", 1, MAX_GENERATIONS) != gen:
        raise _bad("state.generation", f"is {state['generation']}, but the checkpoint is of "
                                       f"generation {gen}")
    if _int(state["seed"], "state.seed", 0, MAX_SEED) != cfg["seed"]:
        raise _bad("state.seed", f"is {state['seed']}, but config.yaml has seed={cfg['seed']}")
    if state["inputs"] != inputs or state["outputs"] != outputs:
        raise _bad("state.inputs", "do not match the task's sensors and motors")
    _dict(state["config"], "state.config")
    from .ens3.algorithm import ens3_config

    want = json.loads(json.dumps(ens3_config(cfg).to_dict()))
    odd = [k for k in state["config"] if k in want and state["config"][k] != want[k]]
    if odd:
        raise _bad(f"state.config.{odd[0]}", f"is {_short(state['config'][odd[0]])}, but "
                                             f"config.yaml gives {_short(want[odd[0]])}")
    _dict(state["rng"], "state.rng")
    pop = _list(state["population"], "state.population", most=most)
    if len(pop) < 2:
        raise _bad("state.population", f"has {len(pop)} members, fewer than 2")
    for k, e in enumerate(pop):
        e = _dict(e, f"state.population[{k}]", ("protected", "genome"))
        if not isinstance(e["protected"], bool):
            raise _bad(f"state.population[{k}].protected", "is not true or false")
        _genome(e["genome"], f"state.population[{k}].genome", inputs, outputs, max_hidden)
    pending = state["pending"]
    if pending is not None:
        pending = _dict(pending, "state.pending", ("episode_seed", "genomes", "protected"))
        _int(pending["episode_seed"], "state.pending.episode_seed", 0, 2**31)
        genomes = _list(pending["genomes"], "state.pending.genomes", most=most)
        prot = _list(pending["protected"], "state.pending.protected", len(genomes))
        if not all(isinstance(p, bool) for p in prot):
            raise _bad("state.pending.protected", "holds a value that is not true or false")
        for k, g in enumerate(genomes):
            _genome(g, f"state.pending.genomes[{k}]", inputs, outputs, max_hidden)
