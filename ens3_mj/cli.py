"""Shared command-line help: every task key with its default and the comment written beside it
in the YAML, printed so that `--help | head` ends cleanly.

The comments in tasks/_defaults.yaml and tasks/NAME.yaml are the documentation of the keys, so
`--help` reads them from the files instead of repeating them in code (they cannot drift).
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path
from typing import Any

import yaml

from .paths import tasks_dir

_KEY = re.compile(r"([A-Za-z_]\w*):(?:\s|$)(.*)")


def emit(text: str) -> None:
    """Write `text` to stdout; a reader that went away (`| head`) ends the output quietly."""
    try:
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
        sys.stdout.flush()
    except BrokenPipeError:
        silence_stdout()


def silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush cannot raise again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    finally:
        os.close(devnull)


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
    for line in path.read_text(encoding="utf-8").splitlines():
        stripped = line.strip()
        if not stripped:
            if not seen_key and pending:
                header, pending = pending, []
            pending = []
            continue
        if stripped.startswith("#"):
            pending.append(stripped.lstrip("#").strip())
            continue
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
        note = _inline_comment(m.group(2)) or " ".join(pending)
        if note:
            comments[key] = note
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


def _flat(cfg: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    items: list[tuple[str, Any]] = []
    for k, v in cfg.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            items += _flat(v, key + ".")
        else:
            items.append((key, v))
    return items


def _value(v: Any, limit: int = 80) -> str:
    text = yaml.safe_dump(v, default_flow_style=True, sort_keys=False, width=10**6).strip()
    text = text.removesuffix("\n...").removesuffix("...").strip()
    if len(text) > limit and isinstance(v, list):
        return f"[{len(v)} {'entry' if len(v) == 1 else 'entries'}]"
    return text


def config_help(task: str = "light", prefix: str = "") -> str:
    """Every key of `task` (or those starting with `prefix`): `key=default  # comment`."""
    from .config import compose, to_dict

    cfg = to_dict(compose(task))
    chain = task_chain(task)
    parsed = [yaml_comments(f) for f in chain]
    rows = [(k, _value(v)) for k, v in _flat(cfg) if k.startswith(prefix) and k != "defaults"]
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


def print_help(doc: str, task: str = "light", prefix: str = "", heading: str = "") -> int:
    """Print a command's docstring and the task keys it takes; exit code 0 even in a pipe."""
    text = (doc or "").strip("\n") + "\n\n"
    if heading:
        text += heading.rstrip() + "\n"
    text += config_help(task, prefix)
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
