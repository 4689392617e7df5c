"""Every reference in the docs and the code resolves inside the repository (a clone has no
shared/ folder): markdown links, docs/ paths named in docstrings and help texts."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEXT = [p for pattern in ("*.md", "docs/**/*.md", "ens3_mj/**/*.py", "tasks/*.yaml")
        for p in ROOT.glob(pattern)]


def test_nothing_points_outside_the_repository():
    bad = [str(p.relative_to(ROOT)) for p in TEXT if "shared/reference" in p.read_text()]
    assert not bad, f"these name shared/reference, which a clone lacks: {bad}"


def test_markdown_links_resolve():
    broken = []
    for md in (p for p in TEXT if p.suffix == ".md"):
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", md.read_text()):
            if "://" in target or target.startswith("mailto:"):
                continue
            if not (md.parent / target).exists():
                broken.append(f"{md.relative_to(ROOT)} -> {target}")
    assert not broken, broken


def test_docs_paths_named_in_code_and_docs_exist():
    missing = set()
    for p in TEXT:
        if p.parent.name == "reference":  # quotes other projects' paths (Webots docs/...)
            continue
        for ref in re.findall(r"(?<![\w/.])(docs/[\w./-]+\.(?:md|png))", p.read_text()):
            if "repro/" in ref or "study/" in ref or "calibration_light" in ref:  # written
                continue  # by commands on demand (reproduce, study, calibrate)
            if not (ROOT / ref).exists():
                missing.add(f"{p.relative_to(ROOT)}: {ref}")
    assert not missing, sorted(missing)
