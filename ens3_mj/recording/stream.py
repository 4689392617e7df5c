"""Rerun streams and .rrd files: opening a stream to a file, a spawned or a running viewer,
closing it, and the files of a run (parts of a resumed run, footer repair, compaction)."""

from __future__ import annotations

import hashlib
import json
import logging
import os
import socket
import subprocess
import sys
import time
import urllib.parse
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import UserError, clip
from ..rundir import RESUME_KEYS
from . import entities

if TYPE_CHECKING:  # rerun takes half a second to import; log=none never pays for it
    import rerun as rr

log = logging.getLogger("ens3_mj.recording")

APP_ID = "ens3-mj"
REPLAY_APP_ID = "ens3-mj-replay"
TRANSFER_APP_ID = "ens3-mj-transfer"
DEFAULT_PORT = 9876
FOOTER_MAGIC = b"RRF2FOOT"  # an .rrd file ends with its footer: this magic, a 4-byte version


# -- files -----------------------------------------------------------------------------------

def recording_parts(run_dir: Path) -> list[Path]:
    """recording.rrd and recording_part2.rrd, _part3, ... of a run, in the order written."""
    run_dir = Path(run_dir)
    parts = [run_dir / "recording.rrd"] if (run_dir / "recording.rrd").is_file() else []
    n = 2
    while (run_dir / f"recording_part{n}.rrd").is_file():
        parts.append(run_dir / f"recording_part{n}.rrd")
        n += 1
    return parts


def recording_path(run_dir: Path, resumed: bool) -> Path:
    """recording.rrd, or on resume the first free recording_partN.rrd (N >= 2), so the file of
    the first session stays complete; all parts share one recording id."""
    first = Path(run_dir) / "recording.rrd"
    if not resumed or not first.exists():
        return first
    return Path(run_dir) / f"recording_part{len(recording_parts(run_dir)) + 1}.rrd"


def rerun_binary() -> str:
    """The `rerun` executable of the installed rerun-sdk (its wheel bundles it)."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).parent / "rerun"
        if exe.is_file():
            return str(exe)
    except ImportError:
        pass
    here = Path(sys.executable).parent / "rerun"
    return str(here) if here.exists() else "rerun"


def has_footer(path: Path) -> bool:
    """Whether the .rrd file ends with its footer (a file whose writer was killed does not)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() < len(FOOTER_MAGIC) + 4:
                return False
            fh.seek(-(len(FOOTER_MAGIC) + 4), os.SEEK_END)
            return fh.read(len(FOOTER_MAGIC)) == FOOTER_MAGIC
    except OSError:
        return False


def _optimized(path: Path, why: str) -> bool:
    """Rewrite `path` with `rerun rrd optimize --continue-on-error` (chunks compacted, every
    complete message kept, a footer written) into a temporary file that then replaces it; the
    file stays as it was when that fails."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        r = subprocess.run([rerun_binary(), "rrd", "optimize", "--continue-on-error", str(path),
                            "-o", str(tmp)], capture_output=True, text=True, timeout=600,
                           env={**os.environ, "RERUN_APP_ONLY": "true"})
        ok = r.returncode == 0 and has_footer(tmp)
        err = r.stderr.strip().splitlines()[-1:] if not ok else []
    except (OSError, subprocess.SubprocessError) as exc:
        ok, err = False, [str(exc)]
    if not ok:
        tmp.unlink(missing_ok=True)
        log.warning("rerun: could not %s %s (%s)", why, path, " ".join(err)[-200:])
        return False
    os.replace(tmp, path)
    return True


def repair_recording(path: Path) -> bool:
    """Give a recording whose writer was killed (no footer, perhaps a torn last message) its
    footer back, keeping every complete message. True if it was repaired."""
    path = Path(path)
    if has_footer(path):
        return False
    if _optimized(path, "repair"):
        log.info("rerun: %s was cut off (killed run); rewrote it with its footer", path)
        return True
    return False


def compact_recording(path: Path) -> bool:
    """Merge the file's many small chunks (a few per entity and generation, as they were
    flushed) into a few large ones: the viewer, above all the web viewer, loads a file of
    few chunks several times faster. About 0.2 s for a 4 MB file."""
    return _optimized(Path(path), "compact")


# -- streams ---------------------------------------------------------------------------------

def run_recording_id(cfg: dict[str, Any], run_dir: Path) -> str:
    """The same id for every session of one run (so the viewer merges recording_part*.rrd):
    derived from what defines the experiment, not from what resume may change."""
    keep = {k: v for k, v in cfg.items() if k not in RESUME_KEYS and k != "out"}
    text = json.dumps(keep, sort_keys=True, default=str) + "|" + Path(run_dir).resolve().name
    return str(uuid.uuid5(uuid.NAMESPACE_URL, "ens3-mj:" + hashlib.sha256(
        text.encode()).hexdigest()))


def _reachable(url: str, timeout: float = 1.0) -> bool:
    u = urllib.parse.urlparse(url.replace("rerun+", "", 1).replace("rerun://", "http://", 1))
    host = u.hostname or "127.0.0.1"
    port = u.port or (443 if u.scheme == "https" else DEFAULT_PORT)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def viewer_command(port: int = DEFAULT_PORT) -> list[str]:
    """The viewer log.spawn starts: listening on 127.0.0.1 only (rerun's default is 0.0.0.0,
    which would offer the run to the whole network)."""
    return [rerun_binary(), "--port", str(port), "--bind", "127.0.0.1", "--memory-limit", "75%",
            "--hide-welcome-screen", "--expect-data-soon"]


def spawn_viewer(port: int = DEFAULT_PORT, wait_s: float = 10.0) -> bool:
    """Start `viewer_command(port)` detached and wait until it accepts connections."""
    proc = subprocess.Popen(viewer_command(port), stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True, env={**os.environ, "RERUN_APP_ONLY": "true"})
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if _reachable(url, 0.3):
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.1)
    return False


def open_stream(app_id: str, recording_id: str | None, path: Path | None, spawn: bool = False,
                connect: str | None = None, blueprint: Any = None) -> rr.RecordingStream:
    """A recording stream to the file `path`, a spawned viewer and/or a running one at
    `connect`. A viewer that cannot be reached is a UserError here, before any work is done
    (an unreachable gRPC sink would otherwise stall every log call for seconds)."""
    import rerun as rr

    sinks: list[Any] = []
    if path is not None:
        writable(path)
        sinks.append(rr.FileSink(str(path)))
    rec = rr.RecordingStream(app_id, recording_id=recording_id)
    rec.set_log_time_enabled(False)  # no wall-clock timeline: a recording's times are its own
    rec.set_log_tick_enabled(False)
    if spawn:
        url = f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy"
        if not _reachable(url, 0.3) and not spawn_viewer(DEFAULT_PORT):
            raise UserError("log.spawn: the Rerun viewer did not start (no display on this "
                            "machine?); drop spawn=true and open the .rrd file with `rerun FILE`")
        sinks.append(rr.GrpcSink(url))
    if connect:
        if not str(connect).startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise UserError(f"log.connect={connect!r} is not a Rerun URL; use e.g. "
                            f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy")
        if not _reachable(str(connect)):
            raise UserError(f"log.connect: no Rerun viewer answers at {connect}; start one with "
                            "`rerun` first, or drop log.connect")
        sinks.append(rr.GrpcSink(str(connect)))
    try:
        rec.set_sinks(*sinks, default_blueprint=blueprint)
    except RuntimeError as exc:  # what the check above cannot foresee (a race, a quota)
        raise UserError(f"cannot open the recording {path} ({clip(str(exc), 100)}); choose "
                        "another out= path or free space") from None
    return rec


def writable(path: Path) -> None:
    """The recording's folder and file can be written: a UserError now, before any work,
    instead of Rerun's RuntimeError once its writer thread starts (`out=/proc/x.rrd`, a
    read-only folder, a path through a file)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "ab"):
            pass
    except OSError as exc:
        raise UserError(f"cannot write the recording {path} ({exc.strerror or exc}); choose "
                        "another out= path (a writable folder)") from None


def close_stream(rec: rr.RecordingStream) -> None:
    """Flush everything (the file gets its footer) and detach the sinks."""
    try:
        rec.flush(timeout_sec=10.0)
    except RuntimeError as exc:  # a viewer that went away must not fail the run
        log.warning("rerun: %s", exc)
    rec.disconnect()


def set_index(rec: rr.RecordingStream, index: str, value: int, step: int) -> None:
    """Per-episode data sits at its index value and at the first step of its replay, so it
    shows on the `generation` (or `start`) timeline and on the step timeline alike."""
    rec.reset_time()
    rec.set_time(index, sequence=int(value))
    rec.set_time(entities.STEP, sequence=int(step))

