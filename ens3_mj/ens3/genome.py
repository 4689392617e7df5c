"""The ENS3 genome: the network itself (ENS3 has no genetic coding), plus its JSON file format.

Neuron ids are integers: inputs are ``0..n_in-1``, outputs ``n_in..n_in+n_out-1`` and hidden
neurons get fresh ids from ``next_id`` (never reused, so a file's ids stay meaningful across a
lineage). Inputs are linear buffers: they have no bias and take no synapses.
"""

from __future__ import annotations

import copy
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ens3_mj.errors import UserError

FORMAT = "ens3-mj-genome"
VERSION = 1

#: Limits of a genome read from a file or a checkpoint: with |w|, |bias| <= WEIGHT_LIMIT and
#: inputs and tanh outputs in [-1, 1], no activation can overflow a float64; MAX_HIDDEN and
#: MAX_SYNAPSES bound the dense matrices a rollout allocates (~8 MB per episode at the limit).
WEIGHT_LIMIT = 1e6
MAX_HIDDEN = 1000
MAX_SYNAPSES = 2**20
MAX_UNITS = 256  # inputs or outputs

MAX_NEXT_ID = 10**9  # ids are counted up from 0: a file beyond this is not one a run wrote
_TOP_KEYS = ("format", "version", "inputs", "outputs", "hidden", "synapses", "next_id")
_OPTIONAL_KEYS = ("meta",)


@dataclass
class Genome:
    """A recurrent network: labels of the fixed units, hidden ids, biases and weighted synapses.

    ``bias`` has one entry per non-input neuron; ``synapses`` maps ``(source, target)`` to a
    weight, the target never being an input (self-connections and any recurrence are allowed).
    ``meta`` is free-form, JSON-serialisable information carried into the file (fitness, run
    name, ...); it is not used by the algorithm and is dropped by mutation.
    """

    inputs: list[str]
    outputs: list[str]
    hidden: list[int] = field(default_factory=list)
    bias: dict[int, float] = field(default_factory=dict)
    synapses: dict[tuple[int, int], float] = field(default_factory=dict)
    next_id: int = 0
    meta: dict[str, Any] = field(default_factory=dict)

    # ----------------------------------------------------------------- construction

    @classmethod
    def initial(cls, inputs: list[str], outputs: list[str]) -> Genome:
        """The ENS3 start network: buffers and output units only, no synapses, zero biases."""
        inputs, outputs = list(inputs), list(outputs)
        _check_labels(inputs, outputs, "Genome.initial")
        n_in, n_out = len(inputs), len(outputs)
        return cls(
            inputs=inputs,
            outputs=outputs,
            hidden=[],
            bias={i: 0.0 for i in range(n_in, n_in + n_out)},
            synapses={},
            next_id=n_in + n_out,
        )

    def with_inputs(self, inputs: list[str]) -> Genome:
        """The same network on another input list that holds all of this genome's inputs (by
        label): the new inputs are unconnected, every other neuron keeps its role (ids are
        renumbered as the format requires: inputs, outputs, then hidden)."""
        missing = [lab for lab in self.inputs if lab not in inputs]
        if missing:
            raise ValueError(f"the inputs {inputs} lack {missing[0]!r}")
        n_old, n_new = len(self.inputs), len(inputs)
        shift = n_new - n_old

        def new_id(i: int) -> int:
            return inputs.index(self.inputs[i]) if i < n_old else i + shift

        return Genome(list(inputs), list(self.outputs), [new_id(h) for h in self.hidden],
                      {new_id(i): b for i, b in self.bias.items()},
                      {(new_id(s), new_id(t)): w for (s, t), w in self.synapses.items()},
                      self.next_id + shift, copy.deepcopy(self.meta) if self.meta else {})

    def copy(self) -> Genome:
        """Deep copy (cheap: the containers hold immutable scalars; meta is deep-copied)."""
        return Genome(
            inputs=list(self.inputs),
            outputs=list(self.outputs),
            hidden=list(self.hidden),
            bias=dict(self.bias),
            synapses=dict(self.synapses),
            next_id=self.next_id,
            meta=copy.deepcopy(self.meta) if self.meta else {},
        )

    # ----------------------------------------------------------------- views

    @property
    def n_inputs(self) -> int:
        return len(self.inputs)

    @property
    def n_outputs(self) -> int:
        return len(self.outputs)

    @property
    def input_ids(self) -> list[int]:
        return list(range(len(self.inputs)))

    @property
    def output_ids(self) -> list[int]:
        n_in = len(self.inputs)
        return list(range(n_in, n_in + len(self.outputs)))

    @property
    def noninput_ids(self) -> list[int]:
        """Outputs then hidden neurons (in insertion order): the canonical non-input order."""
        return self.output_ids + list(self.hidden)

    @property
    def neuron_ids(self) -> list[int]:
        """All neurons in network order: inputs, outputs, hidden."""
        return self.input_ids + self.noninput_ids

    @property
    def n_hidden(self) -> int:
        return len(self.hidden)

    @property
    def n_synapses(self) -> int:
        return len(self.synapses)

    def label(self, neuron: int) -> str:
        """Human-readable name: the input/output label, or ``h<id>`` for a hidden neuron."""
        n_in = len(self.inputs)
        if 0 <= neuron < n_in:
            return self.inputs[neuron]
        if n_in <= neuron < n_in + len(self.outputs):
            return self.outputs[neuron - n_in]
        return f"h{neuron}"

    def validate(self, where: str = "genome") -> None:
        """Check the in-memory invariants; raise UserError naming the first violation."""
        _check_labels(self.inputs, self.outputs, where)
        n_fixed = len(self.inputs) + len(self.outputs)
        n_in = len(self.inputs)
        seen: set[int] = set()
        for h in self.hidden:
            if not _is_int(h) or h < n_fixed:
                _fail(where, f"hidden neuron id {h!r} must be an integer >= {n_fixed}")
            if h in seen:
                _fail(where, f"hidden neuron id {h} appears twice")
            seen.add(h)
        if (
            not _is_int(self.next_id)
            or (seen and self.next_id <= max(seen))
            or (self.next_id < n_fixed)
            or self.next_id > MAX_NEXT_ID
        ):
            _fail(where, f"next_id {self.next_id!r} must be larger than every neuron id and "
                  f"at most {MAX_NEXT_ID}")
        nonin = set(range(n_in, n_fixed)) | seen
        if set(self.bias) != nonin:
            _fail(where, "bias must have exactly one entry per output and hidden neuron")
        for nid, b in self.bias.items():
            if not _is_finite(b):
                _fail(where, f"bias of neuron {nid} is {b!r}, not a finite number")
        known = set(range(n_in)) | nonin
        for (s, t), w in self.synapses.items():
            if s not in known or t not in known:
                _fail(where, f"synapse {s}->{t} names an unknown neuron")
            if t < n_in:
                _fail(where, f"synapse {s}->{t} targets input neuron {t} (inputs take no synapses)")
            if not _is_finite(w):
                _fail(where, f"synapse {s}->{t} has weight {w!r}, not a finite number")

    # ----------------------------------------------------------------- file format

    def to_dict(self) -> dict[str, Any]:
        """Versioned, deterministic dict (synapses sorted by (source, target))."""
        n_in = len(self.inputs)
        d: dict[str, Any] = {
            "format": FORMAT,
            "version": VERSION,
            "inputs": [{"id": i, "label": lab} for i, lab in enumerate(self.inputs)],
            "outputs": [
                {"id": n_in + k, "label": lab, "bias": float(self.bias[n_in + k])}
                for k, lab in enumerate(self.outputs)
            ],
            "hidden": [{"id": int(h), "bias": float(self.bias[h])} for h in self.hidden],
            "synapses": [
                {"source": int(s), "target": int(t), "weight": float(self.synapses[(s, t)])}
                for (s, t) in sorted(self.synapses)
            ],
            "next_id": int(self.next_id),
        }
        if self.meta:
            try:
                d["meta"] = json.loads(json.dumps(self.meta, sort_keys=True, allow_nan=False))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"genome meta must be plain JSON data: {exc}") from None
        return d

    @classmethod
    def from_dict(cls, d: Any, where: str = "genome") -> Genome:
        """Parse and validate a genome dict; every problem is a one-line UserError."""
        return _parse(d, where)

    def dumps(self) -> str:
        """The exact file text: one neuron or synapse per line (diff-friendly) and
        deterministic, so equal genomes give byte-identical files."""
        items = list(self.to_dict().items())
        lines = ["{"]
        for k, (key, value) in enumerate(items):
            comma = "," if k < len(items) - 1 else ""
            if isinstance(value, list) and value:
                inner = ",\n".join("    " + json.dumps(e, allow_nan=False) for e in value)
                lines.append(f"  {json.dumps(key)}: [\n{inner}\n  ]{comma}")
            else:
                text = json.dumps(value, allow_nan=False, sort_keys=True)
                lines.append(f"  {json.dumps(key)}: {text}{comma}")
        lines.append("}")
        return "\n".join(lines) + "\n"

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write atomically (temp file in the same folder, fsync, os.replace)."""
        path = Path(path)
        atomic_write_text(path, self.dumps())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Genome:
        """Read and validate a genome file."""
        from ens3_mj.files import load_json_file

        path = Path(path)
        return _parse(load_json_file(path, "genome file"), f"genome {path}")


def current_umask() -> int:
    """The process umask, read without changing it where Linux allows (no race with threads)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` so readers never see a partial file.

    mkstemp creates its file 0600; the file gets the mode any output gets (0666 less the
    umask) before it replaces ``path``, so group and others can read runs as usual.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fchmod(fh.fileno(), 0o666 & ~current_umask())
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


# --------------------------------------------------------------------- validation helpers

_FIX = "fix or regenerate the file"


def _fail(where: str, what: str) -> None:
    raise UserError(f"{where}: {what}; {_FIX}")


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _check_labels(inputs: list[Any], outputs: list[Any], where: str, fix: str = "") -> None:
    tail = f"; {fix}" if fix else ""
    if not outputs:
        raise UserError(
            f"{where}: a genome needs at least one output neuron{tail or '; add an output label'}"
        )
    seen: set[str] = set()
    for kind, labels in (("input", inputs), ("output", outputs)):
        for k, lab in enumerate(labels):
            if not isinstance(lab, str) or not lab:
                raise UserError(
                    f"{where}: {kind} {k} label {lab!r} must be a non-empty string{tail}"
                )
            if lab in seen:
                raise UserError(
                    f"{where}: label {lab!r} is used twice; labels must be unique{tail}"
                )
            seen.add(lab)


def _entries(d: dict[str, Any], key: str, where: str) -> list[dict[str, Any]]:
    v = d[key]
    if not isinstance(v, list):
        _fail(where, f"'{key}' must be a list, got {type(v).__name__}")
    for k, e in enumerate(v):
        if not isinstance(e, dict):
            _fail(where, f"{key} entry {k} must be an object, got {type(e).__name__}")
    return v


def _field(e: dict[str, Any], key: str, what: str, where: str, kind: str) -> Any:
    if key not in e:
        _fail(where, f"{what} is missing key '{key}'")
    v = e[key]
    if kind == "int" and not _is_int(v):
        _fail(where, f"{what} '{key}' must be an integer, got {v!r}")
    if kind == "num" and (not _is_finite(v) or abs(v) > WEIGHT_LIMIT):
        _fail(where, f"{what} '{key}' must be a finite number in [-{WEIGHT_LIMIT:g}, "
              f"{WEIGHT_LIMIT:g}], got {v!r}")
    if kind == "str" and (not isinstance(v, str) or not v):
        _fail(where, f"{what} '{key}' must be a non-empty string, got {v!r}")
    return v


def _parse(d: Any, where: str) -> Genome:
    if not isinstance(d, dict):
        _fail(where, f"top level must be a JSON object, got {type(d).__name__}")
    if d.get("format") != FORMAT:
        _fail(where, f"format is {d.get('format')!r}, expected {FORMAT!r} (not a genome file?)")
    version = d.get("version")
    if not _is_int(version):
        _fail(where, f"version must be an integer, got {version!r}")
    if version > VERSION:
        raise UserError(
            f"{where}: genome format version {version} is newer than this ens3-mj "
            f"(reads version {VERSION}); upgrade ens3-mj"
        )
    if version != VERSION:
        _fail(where, f"unsupported genome format version {version} (expected {VERSION})")
    for key in _TOP_KEYS:
        if key not in d:
            _fail(where, f"missing key '{key}'")
    for key in d:
        if key not in _TOP_KEYS and key not in _OPTIONAL_KEYS:
            _fail(where, f"unknown key {key!r}")

    for key, most in (("inputs", MAX_UNITS), ("outputs", MAX_UNITS), ("hidden", MAX_HIDDEN),
                      ("synapses", MAX_SYNAPSES)):
        if isinstance(d[key], list) and len(d[key]) > most:
            _fail(where, f"'{key}' has {len(d[key])} entries, more than the limit {most}")
    inputs: list[str] = []
    for k, e in enumerate(_entries(d, "inputs", where)):
        nid = _field(e, "id", f"input {k}", where, "int")
        lab = _field(e, "label", f"input {k}", where, "str")
        if nid != k:
            _fail(where, f"input {k} has id {nid}, expected {k} (inputs are numbered 0..n-1)")
        inputs.append(lab)
    n_in = len(inputs)

    outputs: list[str] = []
    bias: dict[int, float] = {}
    for k, e in enumerate(_entries(d, "outputs", where)):
        nid = _field(e, "id", f"output {k}", where, "int")
        lab = _field(e, "label", f"output {k}", where, "str")
        b = _field(e, "bias", f"output {k}", where, "num")
        if nid != n_in + k:
            _fail(
                where,
                f"output {k} has id {nid}, expected {n_in + k} (outputs follow the inputs)",
            )
        outputs.append(lab)
        bias[nid] = float(b)
    _check_labels(inputs, outputs, where, _FIX)
    n_fixed = n_in + len(outputs)

    hidden: list[int] = []
    for k, e in enumerate(_entries(d, "hidden", where)):
        nid = _field(e, "id", f"hidden {k}", where, "int")
        b = _field(e, "bias", f"hidden {k}", where, "num")
        if nid < n_fixed:
            _fail(where, f"hidden {k} has id {nid}, which belongs to an input or output neuron")
        if nid in bias:
            _fail(where, f"hidden {k} has duplicate id {nid}")
        hidden.append(nid)
        bias[nid] = float(b)

    synapses: dict[tuple[int, int], float] = {}
    for k, e in enumerate(_entries(d, "synapses", where)):
        s = _field(e, "source", f"synapse {k}", where, "int")
        t = _field(e, "target", f"synapse {k}", where, "int")
        w = _field(e, "weight", f"synapse {k}", where, "num")
        for role, nid in (("source", s), ("target", t)):
            if not (0 <= nid < n_in or nid in bias):
                _fail(where, f"synapse {k} {role} {nid} is not a known neuron id")
        if t < n_in:
            _fail(where, f"synapse {k} targets input neuron {t} (inputs take no synapses)")
        if (s, t) in synapses:
            _fail(where, f"synapse {k} duplicates the synapse {s}->{t}")
        synapses[(s, t)] = float(w)

    next_id = d["next_id"]
    if not _is_int(next_id):
        _fail(where, f"next_id must be an integer, got {next_id!r}")
    top = max([n_fixed - 1, *hidden])
    if next_id <= top:
        _fail(where, f"next_id {next_id} must be larger than every neuron id (max {top})")
    if next_id > MAX_NEXT_ID:
        _fail(where, f"next_id {next_id} is beyond {MAX_NEXT_ID}; no run counts ids that far")

    meta = d.get("meta", {})
    if not isinstance(meta, dict):
        _fail(where, f"meta must be an object, got {type(meta).__name__}")

    return Genome(
        inputs=inputs,
        outputs=outputs,
        hidden=hidden,
        bias=bias,
        synapses=synapses,
        next_id=next_id,
        meta=meta,
    )
