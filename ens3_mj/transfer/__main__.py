r"""Run an evolved genome on a Khepera over its serial line, and check the sim-to-real gap.

    python -m ens3_mj.transfer run genome=runs/light-seed0/best.json task=light \
        port=/dev/ttyUSB0 baud=38400 duration=60
    python -m ens3_mj.transfer check genome=runs/light-seed0/best.json task=light \
        port=virtual seed=3 duration=30
    python -m ens3_mj.transfer run --help        # every key, its default, the exit codes

`run` drives the robot with the same sensor scaling, network and motor mapping as in
simulation and records sensors, motors and the odometry path to Rerun (out=FILE.rrd).
`check` runs the genome in simulation and on the robot from matching starts and prints the
gap with a verdict line (format=json for scripts): fitness ratio robot/sim (fitness computed
the same way from the robot's own readings and commands), path divergence (odometry against
the simulated path), saturated front sensors. `port=virtual` starts a virtual Khepera on a
pseudo-terminal at the simulation's start pose (see ens3_mj.transfer.virtual).

Every way out (normal end, Ctrl-C, SIGTERM/SIGHUP/SIGQUIT, a serial fault, a broken genome, a
bug) sends the robot D,0,0 and ends with one stderr line and a documented exit code.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from typing import Any

import numpy as np

from ..cli import parse_keys, wants_help
from ..errors import UserError
from .check import (  # noqa: F401 - re-exported: the names the transfer tools have used
    AXLE_MM,
    HELP,
    KEY_LIST,
    KEYS,
    MM_PER_PULSE,
    ONLY_CHECK,
    SATURATED,
    CheckResult,
    GenomeController,
    Options,
    RobotSide,
    check,
    dead_reckoning,
    drive,
    json_safe,
    open_robot,
    parse_options,
    readings_fitness,
    record,
    robot_summary,
    run_check,
    step_fitness,
    verdict,
)
from .cli import (
    EXIT_NO_TRANSFER,
    EXIT_OK,
    Session,
    render_help,
    run_command,
    say,
)
from .loop import StepRecord

PROGRESS_EVERY_S = 5.0


# -- driving -----------------------------------------------------------------------------------

class Progress:
    """Updates the session on every step; every PROGRESS_EVERY_S prints one stderr line."""

    def __init__(self, session: Session, label: str, total_s: float, steps: int,
                 show: bool) -> None:
        self.session, self.label, self.total, self.steps, self.show = (
            session, label, total_s, steps, show)
        self.next_t = PROGRESS_EVERY_S
        self.overruns = 0

    def __call__(self, rec: StepRecord) -> None:
        self.session.step = rec.step + 1
        self.session.elapsed_s = rec.t
        self.overruns += int(rec.overrun)
        if self.show and rec.t >= self.next_t:
            self.next_t += PROGRESS_EVERY_S
            say(f"{self.label}: robot {rec.t:.1f}/{self.total:g} s (step {rec.step + 1}/"
                f"{self.steps})", sys.stderr)


def cmd_run(o: Options, session: Session | None = None) -> dict[str, Any]:
    """Drive the robot; the summary of the run (steps, fitness from its readings, overruns)."""
    session = Session() if session is None else session
    progress = Progress(session, "transfer run", o.duration, o.steps, o.progress)
    with open_robot(o, session) as (robot, _):
        session.phase, session.duration_s, session.steps = "driving", o.duration, o.steps
        result, controller = drive(robot, o.genome, o.spec, o.duration, o.max_speed, progress)
    session.phase = "finishing"
    odo = np.array([r.odometry for r in result.records], dtype=float).reshape(-1, 2)
    path = dead_reckoning((0.0, 0.0, 0.0), odo) if len(odo) else np.zeros((1, 3))
    record(o.out, o.spec, "run", result, controller, path, None)
    summary = dataclasses.asdict(robot_summary(o.spec, result, controller))
    summary.update(task=o.spec.name, duration_s=o.duration, port=o.port, baud=o.baud,
                   out=str(o.out) if o.out else None)
    return summary


def cmd_check(o: Options, session: Session | None = None) -> CheckResult:
    """The check behind `transfer check`: run_check with a progress line every few seconds."""
    session = Session() if session is None else session
    progress = Progress(session, "transfer check", o.duration, o.steps, o.progress)
    return run_check(o, session, progress,
                     (lambda text: say(text, sys.stderr)) if o.progress else None)


# -- output ------------------------------------------------------------------------------------

def _mm(m: float) -> str:
    return f"{m * 1000:.0f} mm"


def run_text(s: dict[str, Any]) -> str:
    lines = [f"run: task {s['task']}, {s['duration_s']:g} s on {s['port']} ({s['baud']} baud), "
             "robot stopped",
             f"robot: fitness {s['fitness']:.4g} (from its own readings), {s['steps']} steps, "
             f"{s['overruns']} overruns (max busy {s['max_busy_s'] * 1000:.0f} ms), "
             f"{s['saturated_front_steps']} saturated front steps"]
    if s.get("out"):
        lines.append(f"recording: {s['out']} (open with: rerun {s['out']})")
    return "\n".join(lines)


def check_text(r: dict[str, Any]) -> str:
    sim, rob, div = r["sim"], r["robot"], r["path_divergence_m"]
    ratio = r["fitness_ratio"]
    lines = [
        f"check: task {r['task']}, seed {r['seed']}, {r['duration_s']:g} s ({r['steps']} steps)"
        f", port {r['link']['port']} ({r['link']['baud']} baud)",
        f"simulation: fitness {sim['fitness']:.4g} (contact rule {sim['fitness_contact_rule']:.4g}"
        f"), {sim['saturated_front_steps']} saturated front steps",
        f"robot:      fitness {rob['fitness']:.4g}, {rob['steps']} steps, {rob['overruns']} "
        f"overruns (max busy {rob['max_busy_s'] * 1000:.0f} ms), {rob['saturated_front_steps']} "
        "saturated front steps",
        f"fitness ratio robot/sim: {ratio:.3f}" if math.isfinite(ratio)
        else "fitness ratio robot/sim: undefined (simulated fitness 0)",
        f"path divergence: mean {_mm(div['mean'])}, final {_mm(div['final'])}",
    ]
    if "virtual" in r:
        v = r["virtual"]
        lines.append(f"virtual Khepera: {v['collisions']} collision steps, odometry error "
                     f"{_mm(v['odometry_error_m'])}")
    lines.append(f"verdict: {r['verdict']['text']}")
    return "\n".join(lines)


def help_text(command: str | None) -> str:
    if command is None:
        keys = list(KEY_LIST)
        usage = "python -m ens3_mj.transfer {run,check} key=value ...  (run --help, check --help)"
        about = __doc__ + "\nkeys marked 'check only' or 'port=virtual only' are refused elsewhere."
    elif command == "run":
        keys = [dataclasses.replace(k, shown="60") if k.name == "duration" else k
                for k in KEY_LIST if k.name not in ONLY_CHECK]
        usage = "python -m ens3_mj.transfer run genome=PATH port=DEVICE [key=value ...]"
        about = ("Drive a Khepera (or port=virtual) with an evolved genome for `duration` s and "
                 "print a summary\n(format=json for scripts). The robot is sent D,0,0 on every "
                 "way out.")
    else:
        keys = [dataclasses.replace(k, shown="30") if k.name == "duration" else k
                for k in KEY_LIST]
        usage = "python -m ens3_mj.transfer check genome=PATH port=DEVICE [key=value ...]"
        about = ("Run the genome in simulation, then on the robot from the same start, and "
                 "print the gap:\nfitness ratio robot/sim, path divergence, saturated sensors, "
                 "and a verdict line\n(exit 0: transfers, 1: does not). format=json prints the "
                 "report as JSON.")
    return render_help(usage, about, keys)


def main(argv: list[str], session: Session | None = None) -> int:
    session = Session() if session is None else session
    if not argv:  # nothing to do is a usage error, not success (a script would go on)
        raise UserError("usage: python -m ens3_mj.transfer {run,check} genome=PATH "
                        "port=DEVICE [key=value ...]; see --help for every key")
    if wants_help(argv[:1]):
        say(help_text(None))
        return EXIT_OK
    command, rest = argv[0], argv[1:]
    if command not in ("run", "check"):
        raise UserError(f"unknown command {command!r}; use run or check (or --help)")
    if wants_help(rest):
        say(help_text(command))
        return EXIT_OK
    args = parse_keys(rest, KEY_LIST,
                      hint="e.g. genome=best.json task=light port=/dev/ttyUSB0")
    o = parse_options(command, args.values, args.given)
    json_out = o.format == "json"
    if command == "run":
        summary = cmd_run(o, session)
        say(json.dumps(json_safe(summary)) if json_out else run_text(summary))
        return EXIT_OK
    result = cmd_check(o, session)
    report = result.to_dict()
    say(json.dumps(json_safe(report), indent=2) if json_out else check_text(report))
    return EXIT_OK if result.transfers else EXIT_NO_TRANSFER


if __name__ == "__main__":
    sys.exit(run_command(main, sys.argv[1:], process=True))
