"""The command line shared by every command: `key=value` parsing and `--help`.

Every command but evolve (whose keys are the task config, parsed by Hydra) declares its keys
once as `Key`s; `parse_keys` turns argv into typed values with one-line errors (exit 2 through
errors.run_cli) and `key_table` prints the same declaration in `--help`.

For the task keys, the comments in tasks/_defaults.yaml and tasks/NAME.yaml are their
documentation, so `--help` reads them from the files instead of repeating them in code (they
cannot drift), printed so that `--help | head` ends cleanly.
"""

from __future__ import annotations

import copy
import math
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import UserError, silence_stdout
from .paths import tasks_dir

_KEY = re.compile(r"([A-Za-z_]\w*):(?:\s|$)(.*)")


def emit(text: str) -> None:
    """Write `text` to stdout; a reader that went away (`| head`) ends the output quietly."""
    try:
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
        sys.stdout.flush()
    except BrokenPipeError:
        silence_stdout()


def _inline_comment(rest: str) -> str:
    m = re.search(r"(?:^|\s)#\s?(.*)$", rest)
    return m.group(1).strip() if m else ""


def yaml_comments(path: Path) -> tuple[dict[str, str], str, str]:
    """Comments of one YAML file: {dotted key: comment}, the file's header and its trailing note.

    A key's comment is the one on its line, else the comment block right above it (for a list,
    the block above its first item).
    """
    comments: dict[str, str] = {}
    header: list[str] = []
    pending: list[str] = []
    stack: list[tuple[int, str]] = []
    seen_key = False
    last: tuple[str, int] | None = None  # the key whose inline comment may go on, its '#' column
    for line in path.read_text(encoding="utf-8").splitlines():
        stripped = line.strip()
        if not stripped:
            if not seen_key and pending:
                header, pending = pending, []
            pending = []
            last = None
            continue
        if stripped.startswith("#"):
            text = stripped.lstrip("#").strip()
            if last is not None and line.index("#") == last[1]:  # aligned: it goes on
                comments[last[0]] += " " + text
                continue
            last = None
            pending.append(text)
            continue
        last = None
        if not seen_key and pending and not header:
            header, pending = pending, []
        indent = len(line) - len(line.lstrip())
        if stripped.startswith("- "):
            if pending and stack:
                parent = ".".join(k for _, k in stack)
                comments.setdefault(parent, " ".join(pending))
            pending = []
            continue
        m = _KEY.match(stripped)
        if not m:
            pending = []
            continue
        seen_key = True
        while stack and stack[-1][0] >= indent:
            stack.pop()
        key = ".".join([k for _, k in stack] + [m.group(1)])
        inline = _inline_comment(m.group(2))
        note = inline or " ".join(pending)
        if note:
            comments[key] = note
        if inline:
            last = (key, line.index("#", len(line) - len(line.lstrip()) + len(m.group(1))))
            if m.group(2).lstrip().startswith("{"):  # a flow mapping: its keys share the note
                comments[key + ".*"] = note
        stack.append((indent, m.group(1)))
        pending = []
    return comments, " ".join(header), " ".join(pending)


def task_chain(task: str) -> list[Path]:
    """The task file and the files it builds on (its Hydra `defaults`), nearest first."""
    out: list[Path] = []
    todo = [task]
    while todo:
        name = todo.pop(0)
        f = tasks_dir() / f"{name}.yaml"
        if not f.is_file() or f in out:
            continue
        out.append(f)
        data = yaml.safe_load(f.read_text(encoding="utf-8")) or {}
        todo += [d for d in data.get("defaults", []) if isinstance(d, str) and d != "_self_"]
    return out


def flatten(cfg: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """(dotted key, value) of every leaf of a nested config (an empty mapping is a leaf)."""
    items: list[tuple[str, Any]] = []
    for k, v in cfg.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            items += flatten(v, key + ".")
        else:
            items.append((key, v))
    return items


def _value(v: Any, limit: int = 80) -> str:
    text = yaml.safe_dump(v, default_flow_style=True, sort_keys=False, width=10**6).strip()
    text = text.removesuffix("\n...").removesuffix("...").strip()
    if len(text) > limit and isinstance(v, list):
        return f"[{len(v)} {'entry' if len(v) == 1 else 'entries'}]"
    return text


def config_help(task: str = "light", prefix: str = "", exclude: tuple[str, ...] = ()) -> str:
    """Every key of `task` (or those starting with `prefix`; none whose first part is in
    `exclude`): `key=default  # comment`."""
    from .config import compose, to_dict

    cfg = to_dict(compose(task))
    chain = task_chain(task)
    parsed = [yaml_comments(f) for f in chain]
    rows = [(k, _value(v)) for k, v in flatten(cfg) if k.startswith(prefix) and k != "defaults"
            and k.split(".", 1)[0] not in exclude]
    width = min(max((len(k) + len(v) + 1 for k, v in rows), default=0), 44)
    files = " on ".join(f"tasks/{f.name}" for f in chain)
    lines = [f"Keys of task={task} ({files}); override any with key=value:"]
    header = parsed[0][1] if parsed else ""
    if header:
        lines.append(f"  {header}")
    lines.append("")
    for key, value in rows:
        parent = key.rsplit(".", 1)[0] + ".*"
        note = next((c[k] for c, _, _ in parsed for k in (key, parent) if k in c), "")
        text = f"{key}={value}"
        lines.append(f"  {text:<{width}}  # {note}" if note else f"  {text}")
    notes = [t for _, _, t in parsed if t]
    if notes:
        lines += ["", *(f"Note ({chain[i].name}): {t}" for i, (_, _, t) in enumerate(parsed)
                        if t)]
    return "\n".join(lines) + "\n"


def print_help(doc: str, task: str = "light", prefix: str = "", heading: str = "",
               exclude: tuple[str, ...] = ()) -> int:
    """Print a command's docstring and the task keys it takes (not those of `exclude`, e.g.
    evolution's for a command that evolves nothing); exit code 0 even in a pipe."""
    text = (doc or "").strip("\n") + "\n\n"
    if heading:
        text += heading.rstrip() + "\n"
    text += config_help(task, prefix, exclude)
    emit(text)
    return 0


def help_task(argv: list[str], default: str = "light") -> str:
    """The task named by `task=NAME` on the command line, if it is a known task."""
    from .config import known_tasks

    for a in argv:
        if a.startswith("task=") and a[5:] in known_tasks():
            return a[5:]
    return default


def wants_help(argv: list[str]) -> bool:
    return any(a in ("-h", "--help", "help") for a in argv)


# -- key=value arguments -----------------------------------------------------------------------
# Every command except evolve (Hydra overrides) declares its keys once, as a tuple of `Key`s:
# parsing, the one-line errors and the key table of `--help` all come from that declaration.

_TRUE = ("true", "1", "yes")
_FALSE = ("false", "0", "no")


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


@dataclass(frozen=True)
class Key:
    """One `key=value` argument: its type, default, one line of help and the values it takes.

    `type` is int, float, str, bool or Path; `many` takes a comma-separated list of them.
    `lo`/`hi` bound numbers (`lo_open`: strictly above `lo`; floats must be finite);
    `choices` lists the allowed values (or a function that lists them, for tasks and other
    sets known only at run time). `shown` is the default as `--help` prints it, where the
    value itself says little ("required", "the task's robot.max_speed")."""

    name: str
    type: type = str
    default: Any = None
    help: str = ""
    choices: Sequence[Any] | Callable[[], Sequence[Any]] | None = None
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    many: bool = False
    shown: str | None = None
    example: str | None = None  # the value the error messages suggest (default: the default)

    def allowed(self) -> Sequence[Any] | None:
        return self.choices() if callable(self.choices) else self.choices

    def shown_default(self) -> str:
        if self.shown is not None:
            return self.shown
        d = self.default
        if d is None:
            return "none"
        if isinstance(d, bool):
            return "true" if d else "false"
        if isinstance(d, list | tuple):
            return ",".join(str(x) for x in d)
        if isinstance(d, float):
            return f"{d:g}"
        return str(d)

    def _example(self) -> str:
        if self.example is not None:
            return f"{self.name}={self.example}"
        if self.default is not None and not isinstance(self.default, list | tuple):
            return f"{self.name}={self.shown_default()}"
        if self.many:
            return f"{self.name}=" + (",".join(str(x) for x in self.default)
                                      if self.default else "0,1,2" if self.type is int
                                      else "a,b")
        return f"{self.name}={1 if self.lo is None else max(int(self.lo) + self.lo_open, 0)}"

    def _range(self) -> str:
        kind = "a finite number" if self.type is float else "a whole number"
        if self.type is int and self.lo is not None and self.hi is not None:
            return f"{kind} in [{_num(self.lo)}, {_num(self.hi)}]"
        low = "" if self.lo is None else f"{'>' if self.lo_open else '>='} {_num(self.lo)}"
        high = "" if self.hi is None else f"<= {_num(self.hi)}"
        return " and ".join(x for x in (f"{kind} {low}".strip(), high) if x)

    def _one(self, raw: str, shown: str) -> Any:
        """One value (an item of a list, or the whole value) from its text."""
        if self.type is bool:
            low = raw.lower()
            if low not in _TRUE + _FALSE:
                raise UserError(f"{self.name}={shown!r} must be true or false")
            return low in _TRUE
        if self.type in (int, float):
            try:
                v = self.type(raw)
            except ValueError:
                what = "an integer" if self.type is int else "a number"
                raise UserError(f"{self.name}={shown!r} is not {what}; give e.g. "
                                f"{self._example()}") from None
        else:
            v = self.type(raw)
        return self._within(v, shown)

    def _within(self, v: Any, shown: str) -> Any:
        if self.type in (int, float):
            bad = (self.type is float and not math.isfinite(v)) or (
                self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo)) or (
                self.hi is not None and v > self.hi)
            if bad:
                raise UserError(f"{self.name}={shown} is out of range: it must be "
                                f"{self._range()}; give e.g. {self._example()}")
        allowed = self.allowed()
        if allowed is not None and v not in allowed:
            raise UserError(f"{self.name}={shown!r} is not one of "
                            f"{', '.join(str(c) for c in allowed)}")
        return v

    def check(self, value: Any) -> Any:
        """`value` (already typed, as a library caller passes it) checked as `parse` checks
        text: the same ranges, choices and messages."""
        if value is None:
            return value
        items = value if self.many else [value]
        for v in items:
            if self.type in (int, float) and (isinstance(v, bool) or not isinstance(
                    v, int | float) or (self.type is int and not float(v).is_integer())):
                what = "an integer" if self.type is int else "a number"
                raise UserError(f"{self.name}={v!r} is not {what}; give e.g. {self._example()}")
            self._within(v, v if self.type in (int, float) else str(v))
        return value

    def parse(self, raw: str) -> Any:
        """The typed value of `raw`, or a UserError naming the key, the value and the fix."""
        if not self.many:
            return self._one(raw, raw)
        items = [x.strip() for x in raw.split(",") if x.strip()]
        if not items:
            raise UserError(f"{self.name}= is empty; give e.g. {self._example()}")
        return [self._one(x, raw if len(items) == 1 else x) for x in items]


@dataclass
class Args:
    """Parsed arguments: typed `values` (every declared key, defaults filled in), the keys the
    user `given`, the words without `=` (`positional`) and undeclared `extra` key=value pairs
    (for commands that pass them on)."""

    values: dict[str, Any]
    given: frozenset[str] = frozenset()
    positional: list[str] = field(default_factory=list)
    extra: list[str] = field(default_factory=list)

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["values"][name]
        except KeyError:
            raise AttributeError(name) from None

    def __getitem__(self, name: str) -> Any:
        return self.values[name]


def parse_keys(argv: Sequence[str], keys: Sequence[Key], *, hint: str = "see --help",
               positional: int = 0, extra: bool = False) -> Args:
    """Parse `key=value` words against `keys`: an unknown key (unless `extra`), a word without
    `=` (beyond `positional` of them) or a bad value is one UserError. A key given twice keeps
    it twice is refused (which of two values was meant cannot be known)."""
    by_name = {k.name: k for k in keys}
    values = {k.name: copy.copy(k.default) for k in keys}  # a list default is not shared
    given: set[str] = set()
    words: list[str] = []
    rest: list[str] = []
    for a in argv:
        name, sep, value = a.partition("=")
        if not sep:
            if len(words) < positional and not a.startswith("-"):
                words.append(a)
                continue
            raise UserError(f"argument {a!r} is not key=value; {hint}")
        if name not in by_name:
            if extra:
                rest.append(a)
                continue
            raise UserError(f"unknown key {name!r}; use {', '.join(by_name)}")
        if name in given:
            raise UserError(f"{name} is given twice; give it once")
        values[name] = by_name[name].parse(value)
        given.add(name)
    return Args(values, frozenset(given), words, rest)


def key_table(keys: Sequence[Key]) -> str:
    """The `--help` lines of `keys`: `  key=  help [default]`."""
    width = max((len(k.name) for k in keys), default=0) + 1
    lines = ["keys (key=value; default in brackets):"]
    for k in keys:
        lines.append(f"  {k.name + '=':<{width + 1}} {k.help} [{k.shown_default()}]")
    return "\n".join(lines)


def help_table(keys: Sequence[Key]) -> dict[str, tuple[str, str]]:
    """{key: (default as shown, help line)}."""
    return {k.name: (k.shown_default(), k.help) for k in keys}


def dataclass_keys(cls: type, *keys: Key) -> tuple[Key, ...]:
    """`keys` with their defaults taken from the same-named fields of the dataclass `cls`, so
    that a command's settings class stays the one source of its defaults."""
    import dataclasses

    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = []
    for k in keys:
        f = fields.get(k.name)
        if f is not None and f.default is not dataclasses.MISSING:
            k = dataclasses.replace(k, default=f.default)
        elif f is not None and f.default_factory is not dataclasses.MISSING:
            k = dataclasses.replace(k, default=f.default_factory())
        out.append(k)
    return tuple(out)


def settings_of(cls: type, args: Args, **more: Any) -> Any:
    """An instance of the dataclass `cls` from the keys the user gave (the rest: its
    defaults) and `more`."""
    return cls(**{k: args.values[k] for k in args.given}, **more)
