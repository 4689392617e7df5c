"""Property-based fuzzing (issue 26) with Hypothesis: whatever a user types or a file holds,
the project's readers end in a value or a UserError (one line, exit 2 on the command line),
never another exception, within a time bound. A few seconds in the default suite; the long
profile (`ENS3_MJ_FUZZ=long`, marked slow) draws many more examples. A failing example is
printed by Hypothesis so it can be replayed."""

from __future__ import annotations

import copy
import json
import os
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ens3_mj.config import compose, validate_config
from ens3_mj.ens3.genome import Genome
from ens3_mj.errors import UserError
from ens3_mj.files import loads_json, loads_yaml
from ens3_mj.safety import validate_checkpoint

GOLDEN = Path(__file__).resolve().parent / "golden" / "obstacle"
LONG = os.environ.get("ENS3_MJ_FUZZ") == "long"
FAST = settings(max_examples=400 if LONG else 40, deadline=None, derandomize=not LONG,
                suppress_health_check=[HealthCheck.too_slow])
COMPOSE = settings(max_examples=200 if LONG else 8, deadline=None, derandomize=not LONG,
                   suppress_health_check=[HealthCheck.too_slow])

KEYS = ["seed", "population", "generations", "steps", "workers", "episodes",
        "episodes_aggregate", "validation.episodes", "robot.max_speed",
        "robot.control_period", "robot.physics_timestep", "robot.noise.motor",
        "robot.latency_steps", "robot.ir_model", "variation.sigma_weight", "fitness.variant",
        "fitness.window", "arena.size", "arena.lamps", "inputs", "hydra.run.dir", "nonsense",
        "algorithm", "cmaes.hidden", "selection.pressure"]
VALUES = st.one_of(
    st.integers(-10**12, 10**12).map(str), st.floats(allow_nan=True).map(repr),
    st.sampled_from(["true", "false", "null", "[]", "{}", "[proximity]", "${seed}", "a,b",
                     "[{pos:[50,50]}]", "measured", "ksim", "fm", "min", "'x'", "", "1e400",
                     "[proximity,constant]", "cmaes", "neat", "((", "]["]),
    st.text(max_size=30))
WORDS = st.lists(st.one_of(st.tuples(st.sampled_from(KEYS), VALUES).map("=".join),
                           st.text(max_size=20)), max_size=4)


def _ends_cleanly(fn) -> None:
    t0 = time.monotonic()
    try:
        fn()
    except UserError as exc:
        assert "\n" not in str(exc), str(exc)  # one line
    assert time.monotonic() - t0 < 20


@COMPOSE
@given(WORDS)
def test_command_line_words_end_in_a_config_or_one_line(words):
    _ends_cleanly(lambda: compose("obstacle", ["steps=5", *[w for w in words
                                                           if not w.startswith("steps=")]]))


def _mutations(doc):
    """Paths into a JSON document (for st.sampled_from)."""
    out = []

    def walk(v, path):
        out.append(path)
        if isinstance(v, dict):
            for k, x in v.items():
                walk(x, (*path, k))
        elif isinstance(v, list):
            for i, x in enumerate(v[:4]):
                walk(x, (*path, i))

    walk(doc, ())
    return out


def _set(doc, path, value):
    d = copy.deepcopy(doc)
    if not path:
        return value
    node = d
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return d


JUNK = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70),
                 st.floats(allow_nan=False), st.text(max_size=10),
                 st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=3),
                                                                      st.integers(), max_size=2))
GENOME = json.loads((GOLDEN / "best.json").read_text())
CHECKPOINT = json.loads((GOLDEN / "checkpoint.json").read_text())
CHECKPOINT["timing"] = []


@FAST
@given(st.sampled_from(_mutations(GENOME)), JUNK)
def test_genome_files_end_in_a_genome_or_one_line(path, value):
    doc = _set(GENOME, path, value)
    _ends_cleanly(lambda: Genome.from_dict(loads_json(json.dumps(doc), "genome"), "genome"))


@FAST
@given(st.sampled_from(_mutations(CHECKPOINT)), JUNK)
def test_checkpoints_end_valid_or_in_one_line(path, value):
    cfg = validate_config(loads_yaml((GOLDEN / "config.yaml").read_text(), "config"))
    labels = [f"ir{i}" for i in range(8)]
    doc = _set(CHECKPOINT, path, value)
    _ends_cleanly(lambda: validate_checkpoint(doc, cfg, labels, ["motor_left", "motor_right"],
                                              ["generation", "episode_seed", "best_fitness"]))


@FAST
@given(st.text(max_size=200))
def test_config_yaml_text_ends_in_data_or_one_line(text):
    _ends_cleanly(lambda: validate_config(loads_yaml(text, "config.yaml"), "config.yaml"))


@pytest.mark.slow
def test_long_profile_is_the_same_suite_with_more_examples():
    """`ENS3_MJ_FUZZ=long pytest -m slow tests/test_fuzz.py` runs every property above with
    10x the examples and random (not derandomised) draws."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        str(Path(__file__)), "-m", "not slow"], env={**os.environ,
                                                                     "ENS3_MJ_FUZZ": "long"},
                       capture_output=True, text=True, timeout=3600)
    assert r.returncode == 0, r.stdout[-3000:]
