"""Reading the files users hand us (checkpoints, genomes, configs) with limits: a size cap,
strict UTF-8 and JSON without NaN/Infinity or runaway nesting, every failure one UserError."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .errors import UserError

#: The largest checkpoint, genome or config file read (a paper-scale checkpoint is ~1 MB).
MAX_FILE_BYTES = 64 * 2**20


def read_text_capped(path: str | os.PathLike[str], what: str,
                     limit: int = MAX_FILE_BYTES) -> str:
    """The UTF-8 text of `path`; UserError for a missing, huge, unreadable or non-UTF-8 file."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size > limit:
                raise UserError(f"{what} {path} is {size / 2**20:.0f} MiB, more than the "
                                f"{limit // 2**20} MiB this ens3-mj reads; check the file")
            data = fh.read(limit + 1)
    except FileNotFoundError:
        raise UserError(f"{what} {path} not found; check the path") from None
    except IsADirectoryError:
        raise UserError(f"{what} {path} is a directory, not a file; check the path") from None
    except OSError as exc:
        raise UserError(f"{what} {path} cannot be read ({exc.strerror}); check the file") from None
    if len(data) > limit:
        raise UserError(f"{what} {path} is larger than {limit // 2**20} MiB; check the file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{what} {path} is not UTF-8 text (byte 0x{data[exc.start]:02x} at "
                        f"offset {exc.start}); restore or regenerate the file") from None


def _no_constant(name: str) -> Any:
    raise ValueError(f"the non-JSON number {name}")


#: The longest whole number an ens3-mj file holds: a 128-bit generator state has 39 digits.
MAX_INT_DIGITS = 40


def _int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise ValueError(f"a {len(text.lstrip('-'))}-digit whole number (at most "
                         f"{MAX_INT_DIGITS} digits belong in an ens3-mj file)")
    return int(text)


def _float(text: str) -> float:
    x = float(text)
    if x != x or x in (float("inf"), float("-inf")):
        raise ValueError(f"the number {text[:30]} beyond the range of a float")
    return x


def loads_json(text: str, what: str) -> Any:
    """Strict JSON: NaN, Infinity and nesting beyond Python's recursion limit are refused."""
    try:
        return json.loads(text, parse_constant=_no_constant, parse_int=_int,
                          parse_float=_float)
    except json.JSONDecodeError as exc:
        raise UserError(f"{what}: not valid JSON ({exc.msg} at line {exc.lineno} column "
                        f"{exc.colno}), the file is corrupt; restore or regenerate it") from None
    except RecursionError:
        raise UserError(f"{what}: nested too deeply for an ens3-mj file, the file is corrupt; "
                        "restore or regenerate it") from None
    except ValueError as exc:
        raise UserError(f"{what}: holds {exc}, the file is corrupt; restore or regenerate "
                        "it") from None


def load_json_file(path: str | os.PathLike[str], what: str) -> Any:
    return loads_json(read_text_capped(path, what), f"{what} {path}")


def loads_yaml(text: str, what: str, kind: str = "valid YAML") -> Any:
    """YAML as ens3-mj writes it, safely: plain data only (OmegaConf's safe loader, as the
    config was written: no `!!python` tags, duplicate keys refused), no anchors or aliases
    (an alias bomb would expand without bound; no file of ours uses them), and no `${...}`
    interpolation in any string (values are literal)."""
    import yaml
    from omegaconf._utils import get_yaml_loader  # SafeLoader + YAML 1.2 floats (1e-3)

    class _Loader(get_yaml_loader()):  # type: ignore[misc]
        def compose_node(self, parent, index):  # type: ignore[override]
            if self.check_event(yaml.AliasEvent) or getattr(self.peek_event(), "anchor", None):
                mark = self.peek_event().start_mark
                raise UserError(f"{what}: line {mark.line + 1} uses a YAML anchor or alias "
                                "(&name / *name), which ens3-mj files never hold; write the "
                                "values out")
            return super().compose_node(parent, index)

    try:
        data = yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise UserError(f"{what} is not {kind} ({' '.join(str(exc).split())[:200]})") from None
    except RecursionError:
        raise UserError(f"{what} is nested too deeply for an ens3-mj file") from None

    def walk(v: Any, path: str) -> None:
        if isinstance(v, str) and "${" in v:
            raise UserError(f"{what}: {path or 'a value'}={v[:40]!r} is an interpolation; "
                            "values are literal, write the value itself")
        if isinstance(v, dict):
            for k, x in v.items():
                walk(x, f"{path}.{k}" if path else str(k))
        elif isinstance(v, list):
            for i, x in enumerate(v):
                walk(x, f"{path}[{i}]")

    walk(data, "")
    return data
