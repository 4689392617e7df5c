"""The one key=value parser of the commands: typed values, one-line errors, --help from the
same declaration, and every command's keys declared with it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ens3_mj.cli import Key, key_table, parse_keys
from ens3_mj.errors import UserError

ROOT = Path(__file__).resolve().parents[1]
KEYS = (Key("seeds", int, 3, "seeds per experiment", lo=1),
        Key("cells", str, None, "cells", many=True),
        Key("rate", float, 0.5, "a rate", lo=0.0, hi=1.0, lo_open=True),
        Key("quick", bool, False, "small"),
        Key("mode", str, "a", "mode", choices=("a", "b")),
        Key("out", Path, Path("x"), "folder"))


def test_typed_values_defaults_and_given():
    a = parse_keys(["seeds=6", "cells=p, q", "quick=yes", "out=/tmp/y"], KEYS)
    assert a.seeds == 6 and a.cells == ["p", "q"] and a.quick is True
    assert a.out == Path("/tmp/y") and a.rate == 0.5 and a.mode == "a"
    assert a.given == {"seeds", "cells", "quick", "out"}


@pytest.mark.parametrize("argv, message", [
    (["colour=red"], "unknown key 'colour'; use seeds, cells, rate, quick, mode, out"),
    (["seeds"], "argument 'seeds' is not key=value; see --help"),
    (["seeds=x"], "seeds='x' is not an integer; give e.g. seeds=3"),
    (["seeds=0"], "seeds=0 is out of range: it must be a whole number >= 1; give e.g. seeds=3"),
    (["rate=0"], "rate=0 is out of range: it must be a finite number > 0 and <= 1"),
    (["rate=nan"], "rate=nan is out of range"),
    (["rate=abc"], "rate='abc' is not a number; give e.g. rate=0.5"),
    (["quick=maybe"], "quick='maybe' must be true or false"),
    (["mode=c"], "mode='c' is not one of a, b"),
    (["cells=,"], "cells= is empty; give e.g. cells=a,b"),
    (["seeds=5", "seeds=6"], "seeds is given twice; give it once"),
])
def test_one_line_errors_name_the_key_and_the_fix(argv, message):
    with pytest.raises(UserError) as e:
        parse_keys(argv, KEYS)
    assert str(e.value).startswith(message), str(e.value)


def test_library_values_are_checked_like_text():
    assert KEYS[0].check(4) == 4
    with pytest.raises(UserError, match=r"seeds=0 is out of range"):
        KEYS[0].check(0)
    with pytest.raises(UserError, match=r"seeds=2.5 is not an integer"):
        KEYS[0].check(2.5)


def test_help_comes_from_the_declaration():
    text = key_table(KEYS)
    assert "  seeds=  seeds per experiment [3]" in text and "  cells=  cells [none]" in text


def _one_line(module: str, *args: str, cwd: Path = ROOT) -> str:
    r = subprocess.run([sys.executable, "-m", f"ens3_mj.{module}", *args], cwd=cwd,
                       capture_output=True, text=True, timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


@pytest.mark.parametrize("module", ["study", "reproduce", "bench", "calibrate", "replay",
                                    "transfer", "transfer.virtual", "transfer.latency"])
def test_every_command_refuses_an_unknown_key_the_same_way(module):
    args = {"replay": ["/tmp"], "transfer": ["check"]}.get(module, [])
    line = _one_line(module, *args, "colour=red")
    assert line.startswith("error: unknown key 'colour'; use "), line


def test_compare_refuses_a_bad_value_before_it_runs_anything(tmp_path):
    # compare passes undeclared keys on to evolve; its own keys are checked at once
    line = _one_line("compare", f"out={tmp_path / 'c'}", "seeds=0,x", cwd=tmp_path)
    assert line == "error: seeds='x' is not an integer; give e.g. seeds=0,1,2"
    assert not (tmp_path / "c").exists()


def test_help_comments_that_go_on_below_their_key_are_whole():
    """A key's inline comment continued on aligned comment lines is one whole comment in
    --help (it used to stop mid-sentence and lend its rest to the next key)."""
    from ens3_mj.cli import yaml_comments
    from ens3_mj.config import tasks_dir

    comments = yaml_comments(tasks_dir() / "_defaults.yaml")[0]
    assert comments["robot.noise.motor"].endswith("every control step (the paper's "
                                                  "simulator); 0 = off")
    assert comments["robot.latency_steps"].endswith("docs/transfer.md)")
    assert not comments.get("selection.pressure", "").startswith("U(0.95")
