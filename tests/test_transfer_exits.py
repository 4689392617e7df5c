"""Every way `transfer run` ends: real signals and injected link faults against a real process on
a real pty. Each ends with one stderr line, its documented exit code, and (where the robot can
still hear) D,0,0 as the last command the robot received."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from ens3_mj.config import load_spec
from ens3_mj.ens3.genome import Genome
from ens3_mj.transfer import cli
from ens3_mj.transfer.__main__ import drive
from ens3_mj.transfer.emulator import Faults, KheperaEmulator, StaticRobot
from ens3_mj.transfer.loop import run_loop
from ens3_mj.transfer.protocol import KheperaClient
from ens3_mj.transfer.serial_robot import NonFiniteOutput, SerialRobot
from ens3_mj.transfer.virtual import virtual_khepera

ROOT = Path(__file__).resolve().parents[1]
OUTPUTS = ["motor_left", "motor_right"]


def forward_genome(task: str = "light", bias: float = 0.8) -> Genome:
    """A genome that drives both wheels forward whatever it senses (speed tanh(bias) * max)."""
    g = Genome.initial(load_spec(task).input_labels, OUTPUTS)
    for i in g.output_ids:
        g.bias[i] = bias
    return g


def nan_genome(task: str = "light") -> Genome:
    """Finite weights (+-1e308) whose sums overflow to inf - inf = NaN on non-zero inputs."""
    g = Genome.initial(load_spec(task).input_labels, OUTPUTS)
    for o in g.output_ids:
        for i in g.input_ids:
            g.synapses[(i, o)] = 1e308 if i % 2 == 0 else -1e308
    return g


@pytest.fixture(scope="module")
def genome_file(tmp_path_factory) -> Path:
    return forward_genome().save(tmp_path_factory.mktemp("genome") / "forward.json")


def start_run(port: str, genome: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "ens3_mj.transfer", "run", f"genome={genome}", "task=light",
         f"port={port}", "duration=60", *extra],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_driving(emu: KheperaEmulator, proc: subprocess.Popen, moves: int = 5) -> None:
    """Until the process has sent `moves` non-zero speed commands."""
    t0 = time.monotonic()
    while sum(c.startswith("D,") and c != "D,0,0" for c in emu.commands()) < moves:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < 30, "transfer run did not start driving"
        time.sleep(0.02)


def quiet_line(emu: KheperaEmulator, quiet_s: float, limit_s: float = 15.0) -> None:
    """Until the emulator has received nothing new for `quiet_s` (it answers one line at a
    time, so slow replies leave a backlog after the client is gone)."""
    t0 = time.monotonic()
    n, since = -1, time.monotonic()
    while time.monotonic() - t0 < limit_s:
        if len(emu.commands()) != n:
            n, since = len(emu.commands()), time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return
        time.sleep(0.05)


def finish(proc: subprocess.Popen, timeout: float = 30) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP,
                                    signal.SIGQUIT], ids=lambda s: signal.Signals(s).name)
def test_signal_stops_the_robot_with_one_line_and_128_plus_signal(genome_file, signum):
    """On the pty of a virtual Khepera (MuJoCo behind the emulator), as a user would run it."""
    with virtual_khepera("light", seed=1) as (port, sim, emu):
        proc = start_run(port, genome_file)
        try:
            wait_driving(emu, proc)
            assert sim._speeds != (0, 0)
            proc.send_signal(signum)
        finally:
            out, err = finish(proc)
        time.sleep(0.1)
        assert proc.returncode == 128 + signum, err
        assert emu.last_command() == "D,0,0" and sim._speeds == (0, 0)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    name = signal.Signals(signum).name
    assert lines[0].startswith(f"interrupted by {name} at step "), lines[0]
    assert "the robot was stopped (D,0,0 acknowledged)" in lines[0]
    assert out == ""


def test_sigterm_during_check_stops_the_robot(genome_file):
    """`check` simulates first, then drives: a signal on the robot side stops it the same way."""
    robot = StaticRobot()
    with KheperaEmulator(robot, baud=38400) as emu:
        proc = subprocess.Popen(
            [sys.executable, "-m", "ens3_mj.transfer", "check", f"genome={genome_file}",
             "task=light", f"port={emu.port}", "duration=30"],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            wait_driving(emu, proc)
            proc.send_signal(signal.SIGTERM)
        finally:
            out, err = finish(proc)
        time.sleep(0.1)
        assert emu.last_command() == "D,0,0" and robot.speeds == (0, 0)
    assert proc.returncode == 143, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("interrupted by SIGTERM at step "), err
    assert out == ""


def _unplug(emu: KheperaEmulator) -> None:
    emu.stop()  # closes the pty master: the client's port fails under it


def _stall(seconds: float) -> Callable[[KheperaEmulator], None]:
    def fault(emu: KheperaEmulator) -> None:
        emu.faults.stall_seconds = seconds
        emu.faults.stall_after = emu.stats.commands + 1

    return fault


def _drops(emu: KheperaEmulator) -> None:
    emu.faults.drop_prob = 1.0


def _garble(emu: KheperaEmulator) -> None:
    emu.faults.garble_prob = 1.0


def _slow(emu: KheperaEmulator) -> None:
    emu.latency_s = 0.5  # every reply arrives after the client's 0.3 s timeout


def _rejects(emu: KheperaEmulator) -> None:
    emu.faults.rewrite = lambda line, reply: "z,Protocol error" if line[0] == "D" else reply


# fault, exit code, what the line names, whether the robot acknowledged the stop, and whether
# the robot itself ends stopped (a garbled or dropped "d" still means D,0,0 was executed)
FAULTS = [
    ("unplugged", _unplug, cli.EXIT_LINK, "serial link lost", False, False),
    ("stall 2 s", _stall(2.0), cli.EXIT_TIMEOUT, "robot timeout", True, True),
    ("stall 30 s", _stall(30.0), cli.EXIT_TIMEOUT, "robot timeout", False, False),
    ("all replies dropped", _drops, cli.EXIT_TIMEOUT, "robot timeout", False, True),
    ("all replies garbled", _garble, cli.EXIT_REPLY, "robot reply error", False, True),
    # late replies usually read as replies to the wrong command (5, "...raise it"); on a
    # loaded machine the timing can also give a plain timeout (4)
    ("slow replies", _slow, (cli.EXIT_REPLY, cli.EXIT_TIMEOUT), "timeout", None, True),
    ("z rejection", _rejects, cli.EXIT_REPLY, "robot rejected a command", False, True),
]


@pytest.mark.parametrize("name, fault, code, says, acked, stopped", FAULTS,
                         ids=[f[0] for f in FAULTS])
def test_link_fault_ends_in_one_line_and_its_exit_code(genome_file, name, fault, code, says,
                                                       acked, stopped):
    robot = StaticRobot()
    emu = KheperaEmulator(robot, baud=38400)
    emu.start()
    try:
        proc = start_run(emu.port, genome_file)
        try:
            wait_driving(emu, proc)
            fault(emu)
        finally:
            out, err = finish(proc)
        quiet_line(emu, 0.7 if name == "slow replies" else 0.2)  # let a backlog drain
        lines = err.strip().splitlines()
        assert proc.returncode in (code if isinstance(code, tuple) else (code,)), err
        assert len(lines) == 1 and lines[0].startswith("error: "), err
        assert says in lines[0], lines[0]
        assert "Traceback" not in err and out == ""
        if acked is True:
            assert "the robot was stopped (D,0,0 acknowledged)" in lines[0]
        elif acked is False:
            assert "never acknowledged: the robot may still be moving" in lines[0]
        if name != "unplugged":
            assert emu.last_command() == "D,0,0"
        assert (robot.speeds == (0, 0)) is stopped, robot.speeds
    finally:
        emu.stop()


def test_a_robot_that_never_answers_is_a_timeout_and_was_not_driven(genome_file):
    robot = StaticRobot()
    with KheperaEmulator(robot, baud=38400, faults=Faults(drop_prob=1.0)) as emu:
        proc = start_run(emu.port, genome_file)
        out, err = finish(proc)
        assert not any(c.startswith("D,") and c != "D,0,0" for c in emu.commands())
        assert emu.last_command() == "D,0,0"  # sent anyway: it may hear without answering
    lines = err.strip().splitlines()
    assert proc.returncode == cli.EXIT_TIMEOUT and len(lines) == 1, err
    assert "no reply to 'G,0,0'" in lines[0]
    assert lines[0].endswith("the robot never acknowledged a command and was not driven")


def test_nan_output_while_driving_stops_the_robot_and_maps_to_exit_6():
    """A genome that only goes NaN on the robot's readings: the loop stops the robot on the
    wire, and the CLI's line for it says so (the pre-flight catches most such genomes)."""
    robot = StaticRobot(proximity=[1023] * 8, light=[0] * 8)  # every input 1: inf - inf
    with KheperaEmulator(robot, baud=38400) as emu:
        with KheperaClient(emu.port, baud=38400) as client:
            sr = SerialRobot(client)
            session = cli.Session(phase="driving", robot=sr, duration_s=5.0)
            with pytest.raises(NonFiniteOutput) as exc:
                drive(sr, nan_genome(), load_spec("light"), 5.0, 10.0)
        assert emu.commands()[-1] == "D,0,0" and robot.speeds == (0, 0)
        assert not any(c.startswith("D,") and c != "D,0,0" for c in emu.commands())
    code, line = cli.describe(exc.value, session)
    assert code == cli.EXIT_OUTPUT == 6
    assert "not finite" in line and "D,0,0 acknowledged" in line and "\n" not in line


def test_a_bug_while_driving_still_stops_the_robot_exit_70(genome_file, monkeypatch, capsys):
    from ens3_mj.transfer import __main__ as transfer
    from ens3_mj.transfer import check

    class Buggy(check.GenomeController):
        def __call__(self, proximity: np.ndarray, light: np.ndarray) -> tuple[int, int]:
            if len(self.motors) == 5:
                raise ZeroDivisionError("division by zero")
            return super().__call__(proximity, light)

    monkeypatch.setattr(check, "GenomeController", Buggy)  # what drive() builds
    robot = StaticRobot()
    with KheperaEmulator(robot, baud=38400) as emu:
        code = cli.run_command(transfer.main, ["run", f"genome={genome_file}", "task=light",
                                               f"port={emu.port}", "duration=10"])
        assert emu.last_command() == "D,0,0" and robot.speeds == (0, 0)
        assert any(c.startswith("D,") and c != "D,0,0" for c in emu.commands())
    err = capsys.readouterr().err.strip().splitlines()
    assert code == cli.EXIT_INTERNAL == 70
    assert len(err) == 1 and "internal error ZeroDivisionError" in err[0], err
    assert "at step 5 " in err[0] and "D,0,0 acknowledged" in err[0]


def test_the_port_vanishing_before_the_start_is_bad_input(genome_file, tmp_path):
    r = subprocess.run([sys.executable, "-m", "ens3_mj.transfer", "run",
                        f"genome={genome_file}", f"port={tmp_path / 'ttyUSB9'}"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "cannot open serial port" in r.stderr


def test_sigterm_in_the_stop_is_held_until_d00_went_out(genome_file):
    """A SIGTERM that arrives while D,0,0 is on the wire (the user presses twice) must not
    cut the stop short: the stop completes, then the process ends with one line."""
    robot = StaticRobot()
    with KheperaEmulator(robot, baud=38400) as emu:
        proc = start_run(emu.port, genome_file)
        try:
            wait_driving(emu, proc)
            emu.latency_s = 0.15  # a slow stop, so the second signal lands during it
            proc.send_signal(signal.SIGINT)
            time.sleep(0.05)
            proc.send_signal(signal.SIGTERM)
        finally:
            out, err = finish(proc)
        quiet_line(emu, 0.4)
        assert emu.last_command() == "D,0,0" and robot.speeds == (0, 0)
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("interrupted by SIGINT"), err


class TermDuringStop(StaticRobot):
    """SIGTERM arrives while the stop of a normal end is being sent."""

    completed = False

    def stop(self) -> None:
        os.kill(os.getpid(), signal.SIGTERM)
        super().stop()
        self.completed = True


def test_sigterm_during_the_stop_is_delivered_after_it():
    robot = TermDuringStop()
    before = signal.getsignal(signal.SIGTERM)  # (a test runner's worker may have its own)
    with cli.termination_signals():
        with pytest.raises(cli.Signalled) as exc:
            run_loop(robot, lambda p, l: (5, 5), period_s=0.01, steps=2)
        assert signal.getsignal(signal.SIGTERM) is not before  # ours, restored
    assert exc.value.signum == signal.SIGTERM
    assert robot.completed and robot.speeds == (0, 0)
    assert signal.getsignal(signal.SIGTERM) is before


def test_a_full_disk_after_the_run_is_a_user_fix_not_a_bug():
    robot = SerialRobot.__new__(SerialRobot)
    robot.stop_acknowledged = True
    session = cli.Session(phase="finishing", robot=robot)
    code, line = cli.describe(OSError(28, "No space left on device"), session)
    assert code == 2 and "No space left on device" in line and "D,0,0 acknowledged" in line
