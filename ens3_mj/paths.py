"""Locate the shipped data folders (models/, tasks/, data/) for editable and wheel installs."""

from __future__ import annotations

from pathlib import Path

_PKG = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """`models`, `tasks` or `data`: inside the wheel (`ens3_mj/_data/`) or beside the package."""
    for candidate in (_PKG / "_data" / name, _PKG.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"ens3_mj data folder {name!r} not found; reinstall the package")


def model_path(filename: str = "khepera.xml") -> Path:
    return data_dir("models") / filename


def tasks_dir() -> Path:
    return data_dir("tasks")


def repo_root() -> Path | None:
    """The source checkout the package runs from (its pyproject.toml beside the package), or
    None for an installed wheel: where committed results/ and relative provenance refer to."""
    root = _PKG.parent
    return root if (root / "pyproject.toml").is_file() else None
