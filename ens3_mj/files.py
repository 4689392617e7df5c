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


def loads_json(text: str, what: str) -> Any:
    """Strict JSON: NaN, Infinity and nesting beyond Python's recursion limit are refused."""
    try:
        return json.loads(text, parse_constant=_no_constant)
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
