"""The run folder, in one place: its file names, the typed history row, the checkpoint, the
genome files and config.yaml with its provenance block.

`evolve` writes a run folder through `RunDir`; replay, reproduce, study, compare, figures,
analysis and the notebooks read it back through the same class, so the format is defined once
(tests/test_golden.py holds it byte for byte):

    RUN_DIR/config.yaml            the resolved config, then a `provenance:` block
    RUN_DIR/history.csv            one `HistoryRow` per generation (deterministic)
    RUN_DIR/timing.csv             generation, wall_s, evals_per_s (wall clock)
    RUN_DIR/genomes/gen_NNNN.json  the best of every generation (from 0)
    RUN_DIR/best.json              the winner: the best by validation score (validation on)
                                   or the highest training score (validation off)
    RUN_DIR/best_train.json        with validation on: the highest training score
    RUN_DIR/checkpoint.json        written last after every generation, atomically
    RUN_DIR/.lock                  held (flock) by the process that runs the folder
"""

from __future__ import annotations

import csv
import io
import json
import os
import statistics
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .config import to_dict, validate_config
from .ens3.genome import Genome, atomic_write_text
from .errors import UserError
from .files import load_json_file, loads_yaml, read_text_capped

if TYPE_CHECKING:
    import numpy as np

    from .ens3.algorithm import GenerationResult

CONFIG = "config.yaml"
HISTORY = "history.csv"
TIMING = "timing.csv"
GENOMES = "genomes"
BEST = "best.json"
BEST_TRAIN = "best_train.json"  # with validation on: the highest training score, labelled so
CHECKPOINT = "checkpoint.json"
LOCK_NAME = ".lock"
CHECKPOINT_FORMAT = "ens3-mj-checkpoint"
CHECKPOINT_VERSION = 1
TIMING_COLUMNS = ["generation", "wall_s", "evals_per_s"]
# The config keys a resume may change (and that the config fingerprint and the recording id
# leave out, with `out`): how long, on what, and where the log goes, never what is evolved.
RESUME_KEYS = frozenset({"generations", "workers", "evaluator", "ray_address", "log"})


def run_name(name: str, seed: int) -> str:
    """The folder name of one seed's run, `<name>-seed<seed>`: evolve's default out=, reproduce's
    runs and study's cells all build it here, so that a reader finds the run the writer made."""
    return f"{name}-seed{seed}"


@dataclass(frozen=True)
class HistoryRow:
    """One line of history.csv: what a generation gave, in the file's column order."""

    generation: int
    episode_seed: int
    best_fitness: float
    mean_fitness: float
    median_fitness: float
    best_task_fitness: float
    population: int
    best_hidden: int
    best_synapses: int
    mean_hidden: float
    mean_synapses: float
    evaluations: int
    #: the validation score of the generation's validated pick (mean task fitness over the
    #: fixed validation episodes, less size costs); empty when validation is off or in runs
    #: made before it (ens3_mj.evaluation.protocol)
    val_fitness: float | None = None

    @classmethod
    def from_result(cls, r: GenerationResult, val_fitness: float | None = None,
                    episodes: int = 1) -> HistoryRow:
        return cls(
            generation=r.generation, episode_seed=r.episode_seed,
            best_fitness=float(r.best_fitness), mean_fitness=float(r.mean_fitness),
            median_fitness=float(statistics.median(r.fitness)),
            best_task_fitness=float(r.best_task_fitness), population=r.population_size,
            best_hidden=r.n_hidden[r.best_index], best_synapses=r.n_synapses[r.best_index],
            mean_hidden=float(statistics.fmean(r.n_hidden)),
            mean_synapses=float(statistics.fmean(r.n_synapses)),
            evaluations=r.population_size * episodes,
            val_fitness=None if val_fitness is None else float(val_fitness))

    @classmethod
    def parse(cls, row: dict[str, Any]) -> HistoryRow:
        """From a CSV row (strings) or a checkpoint's history entry; KeyError / ValueError /
        TypeError for a row that is not one."""
        def value(f: Any) -> Any:
            if f.name in OPTIONAL_COLUMNS and row.get(f.name) in (None, ""):
                return None
            return (int if f.type == "int" else float)(row[f.name])

        return cls(**{f.name: value(f) for f in fields(cls)})

    def as_row(self) -> dict[str, Any]:
        """The row as history.csv and the checkpoint keep it: whole numbers as ints, the
        rest as the shortest repr that reads back to the same float (never rounded); an
        absent optional value as an empty field."""
        return {f.name: ("" if v is None else v if f.type == "int" else repr(float(v)))
                for f in fields(self) for v in [getattr(self, f.name)]}


HISTORY_COLUMNS = [f.name for f in fields(HistoryRow)]
#: columns a row may leave empty (and that runs made before them lack)
OPTIONAL_COLUMNS = frozenset({"val_fitness"})
#: the columns every history row has
HISTORY_REQUIRED = [c for c in HISTORY_COLUMNS if c not in OPTIONAL_COLUMNS]


def _csv(columns: list[str], rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, columns, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


class RunDir:
    """Files of one run; every file a reader may load is written atomically."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.genomes = self.path / GENOMES
        self.provenance: dict[str, Any] = {}
        self.meta: dict[str, Any] = {}  # run id, task, seed: written into every genome file
        self.fingerprint: str | None = None  # of the config, kept in every checkpoint

    # -- where things are ---------------------------------------------------------------------

    @property
    def checkpoint(self) -> Path:
        return self.path / CHECKPOINT

    @property
    def config_file(self) -> Path:
        return self.path / CONFIG

    @property
    def history_file(self) -> Path:
        return self.path / HISTORY

    @property
    def timing_file(self) -> Path:
        return self.path / TIMING

    @property
    def best_file(self) -> Path:
        return self.path / BEST

    @property
    def best_train_file(self) -> Path:
        return self.path / BEST_TRAIN

    @property
    def lock_file(self) -> Path:
        return self.path / LOCK_NAME

    def genome_file(self, generation: int) -> Path:
        """Where the best genome of `generation` is kept."""
        return self.genomes / f"gen_{generation:04d}.json"

    def generations(self) -> list[int]:
        """The generations whose best genome is on disk, in order."""
        return sorted(int(p.stem[4:]) for p in self.genomes.glob("gen_*.json")
                      if p.stem[4:].isdigit())

    # -- reading --------------------------------------------------------------------------------

    def genome(self, generation: int) -> Genome:
        """The best genome of `generation` (genomes/gen_NNNN.json)."""
        return Genome.load(self.genome_file(generation))

    def best(self) -> Genome:
        """The best genome of the run so far (best.json)."""
        return Genome.load(self.best_file)

    def best_train(self) -> Genome:
        """The highest training score (best_train.json; runs that validate their winner)."""
        return Genome.load(self.best_train_file)

    def load_config(self) -> dict[str, Any]:
        """config.yaml checked against the schema; its provenance block goes to
        `self.provenance`, never into the config."""
        f = self.config_file
        if not f.is_file():
            raise UserError(f"{self.path} holds no run (config.yaml missing); check the path")
        text = read_text_capped(f, "config")
        # plain data: no tags, aliases or interpolations
        data = loads_yaml(text, str(f), "a valid config")
        from omegaconf import OmegaConf

        try:
            cfg = to_dict(OmegaConf.create(data)) if isinstance(data, dict) else data
        except RecursionError:
            raise UserError(f"{f} is nested too deeply to be a config; restore it") from None
        except Exception as exc:  # noqa: BLE001 - any parse failure is the user's file
            raise UserError(f"{f} is not a valid config ({' '.join(str(exc).split())})") from None
        # provenance says where the run came from, not what it is: never part of the config
        prov = cfg.pop("provenance", None) if isinstance(cfg, dict) else None
        self.provenance = prov if isinstance(prov, dict) else {}
        return validate_config(cfg, str(f))

    def saved_config(self) -> Any:
        """config.yaml as YAML, unchecked and with its provenance block: for comparing a
        folder's config with the one a command would run."""
        return loads_yaml(read_text_capped(self.config_file, "config"), str(self.config_file))

    def load_checkpoint(self) -> dict[str, Any]:
        """checkpoint.json, its format, version and main keys checked (for a resume)."""
        f = self.checkpoint
        if not f.is_file():
            raise UserError(f"{self.path} has no checkpoint.json; start the run again without "
                            "resume=")
        ck = load_json_file(f, "checkpoint")
        if not isinstance(ck, dict) or ck.get("format") != CHECKPOINT_FORMAT:
            raise UserError(f"{f} is not an ens3-mj checkpoint")
        if ck.get("version") != CHECKPOINT_VERSION:
            raise UserError(f"{f} has checkpoint version {ck.get('version')}; this ens3-mj "
                            f"reads version {CHECKPOINT_VERSION}")
        for key in ("state", "history", "best", "generation"):
            if key not in ck:
                raise UserError(f"checkpoint {f} lacks {key!r}; it is corrupt")
        return ck

    def checkpoint_data(self) -> Any:
        """checkpoint.json as strict JSON, unchecked, or None when there is none yet (for a
        reader that needs one field; UserError for a file that is not JSON)."""
        return load_json_file(self.checkpoint, "checkpoint") if self.checkpoint.is_file() else None

    def history_rows(self) -> list[dict[str, str]]:
        """history.csv as its rows of strings (UserError for a missing or unreadable file)."""
        return list(csv.DictReader(io.StringIO(read_text_capped(self.history_file, "history"))))

    def read_history(self) -> list[HistoryRow]:
        """history.csv, typed (KeyError / ValueError / TypeError for a corrupt row)."""
        return [HistoryRow.parse(r) for r in self.history_rows()]

    def read_timing(self) -> list[dict[str, str]]:
        """timing.csv as its rows of strings (generation, wall_s, evals_per_s)."""
        return list(csv.DictReader(io.StringIO(read_text_capped(self.timing_file, "timing"))))

    def columns(self, name: str = HISTORY) -> dict[str, np.ndarray]:
        """history.csv (or another CSV of the run, e.g. timing.csv) as columns of floats (an
        empty field, e.g. val_fitness with validation off, as NaN)."""
        import numpy as np

        with open(self.path / name) as f:
            rows = list(csv.DictReader(f))
        return ({k: np.array([float(r[k]) if r[k] not in (None, "") else np.nan for r in rows])
                 for k in rows[0]} if rows else {})

    def wall_seconds(self) -> float:
        """Evolution wall time (the sum of timing.csv: resumed parts add up); NaN without one."""
        if not self.timing_file.is_file():
            return float("nan")
        return float(self.columns(TIMING)["wall_s"].sum())

    # -- writing --------------------------------------------------------------------------------

    def create(self, cfg: dict[str, Any]) -> None:
        """Write config.yaml: the resolved config, then the provenance block."""
        from omegaconf import OmegaConf

        self.genomes.mkdir(parents=True, exist_ok=True)
        doc = {**cfg, "provenance": self.provenance} if self.provenance else cfg
        atomic_write_text(self.config_file, OmegaConf.to_yaml(OmegaConf.create(doc)))

    def write_generation(self, history: list[dict], timing: list[dict], result: GenerationResult,
                         best: dict, state: dict, best_train: dict | None = None) -> None:
        """Everything of one finished generation; the checkpoint goes last. `best_train`
        (validation on): the highest training score, kept beside the validated `best`."""
        self._with_meta(result.best_genome, result.generation, result.best_fitness,
                        result.best_task_fitness).save(self.genome_file(result.generation))
        winner = self._with_meta(Genome.from_dict(best["genome"]), best["generation"],
                                 best["fitness"])
        if best_train is not None:
            winner.meta.update(selected_by="validation",
                               validation_episodes=int(best["validation_episodes"]),
                               training_fitness=float(best["training_fitness"]))
            trained = self._with_meta(Genome.from_dict(best_train["genome"]),
                                      best_train["generation"], best_train["fitness"])
            trained.meta["selected_by"] = "training (the highest single-evaluation score)"
            trained.save(self.best_train_file)
        winner.save(self.best_file)
        atomic_write_text(self.history_file, _csv(HISTORY_COLUMNS, history))
        atomic_write_text(self.timing_file, _csv(TIMING_COLUMNS, timing))
        ck = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
              "generation": result.generation + 1, "state": state, "history": history,
              "timing": timing, "best": best, "config_sha256": self.fingerprint}
        if best_train is not None:
            ck["best_train"] = best_train
        # allow_nan=False: a checkpoint never holds NaN or Infinity (not JSON)
        atomic_write_text(self.checkpoint, json.dumps(ck, allow_nan=False))

    def _with_meta(self, genome: Genome, generation: int, fitness: float,
                   task_fitness: float | None = None) -> Genome:
        g = genome.copy()
        g.meta = {**self.meta, "generation": int(generation), "fitness": float(fitness)}
        if task_fitness is not None:
            g.meta["task_fitness"] = float(task_fitness)
        return g
