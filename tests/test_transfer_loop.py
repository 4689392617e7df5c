"""run_loop: period keeping, clamping, and the guarantee that the robot is always stopped."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from ens3_mj.errors import UserError
from ens3_mj.transfer.emulator import Faults, KheperaEmulator, StaticRobot
from ens3_mj.transfer.loop import LoopResult, StepRecord, check_link, loop_commands, run_loop
from ens3_mj.transfer.protocol import KheperaClient, KheperaTimeout
from ens3_mj.transfer.serial_robot import SerialRobot

ROOT = Path(__file__).resolve().parents[1]


class FakeClock:
    """Deterministic time: sleep() advances the clock, a controller may advance it too."""

    def __init__(self) -> None:
        self.t = 100.0
        self.sleeps: list[float] = []

    def clock(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        assert dt >= 0
        self.sleeps.append(dt)
        self.t += dt


def constant(left: int, right: int):
    def controller(proximity: np.ndarray, light: np.ndarray) -> tuple[int, int]:
        return left, right

    return controller


def serial_setup(robot: StaticRobot, baud: int = 38400, timeout: float = 0.3, retries: int = 3,
                 stop_deadline_s: float = 1.0, **emu_kw: object):
    emu = KheperaEmulator(robot, baud=baud, **emu_kw)  # type: ignore[arg-type]
    emu.start()
    client = KheperaClient(emu.port, baud=baud, timeout=timeout, retries=retries)
    return emu, client, SerialRobot(client, stop_deadline_s=stop_deadline_s)


# -- check_link --------------------------------------------------------------------------------


def test_check_link_rejects_9600_baud_at_30ms_with_16_inputs() -> None:
    with pytest.raises(UserError) as exc:
        check_link(0.030, 9600, read_light=True)
    msg = str(exc.value)
    assert "30.0 ms" in msg and "9600 baud" in msg and "105 characters" in msg
    assert "120.3 ms" in msg and "16 inputs" in msg
    assert "raise the baud rate to 57600" in msg and "period to at least 121 ms" in msg


def test_check_link_accepts_38400_baud_at_40ms() -> None:
    check_link(0.040, 38400, read_light=True)
    check_link(0.020, 38400, read_light=False)  # N + D only: 17.2 ms
    with pytest.raises(UserError, match="N\\+O\\+H\\+D"):
        check_link(0.035, 38400, read_light=True, read_odometry=True)  # 134 chars: 38.4 ms
    with pytest.raises(UserError, match="positive"):
        check_link(0.0, 38400, True)
    assert loop_commands(True, True) == ["N", "O", "H", "D"]


def test_run_loop_checks_the_link_of_a_serial_robot_and_still_stops(tmp_path) -> None:
    robot = StaticRobot()
    emu, client, sr = serial_setup(robot, baud=9600)
    with emu, client:
        with pytest.raises(UserError, match="too short"):
            run_loop(sr, constant(10, 10), period_s=0.03, steps=3)
        assert emu.commands() == ["D,0,0"]


# -- the loop itself (fake clock) --------------------------------------------------------------


def test_period_duration_and_records() -> None:
    fc = FakeClock()
    robot = StaticRobot(clock=fc.clock)
    seen: list[StepRecord] = []
    res = run_loop(robot, constant(20, -20), period_s=0.1, duration_s=1.0, on_step=seen.append,
                   clock=fc.clock, sleep=fc.sleep, read_odometry=True)
    assert isinstance(res, LoopResult)
    assert res.steps == 10 and res.overruns == 0 and len(res.records) == 10 and seen == res.records
    assert [r.t for r in res.records] == pytest.approx([0.1 * i for i in range(10)])
    assert res.elapsed_s == pytest.approx(1.0)
    rec = res.records[3]
    assert rec.proximity.tolist() == robot.proximity.tolist()
    assert rec.light.tolist() == robot.light.tolist()
    assert (rec.left, rec.right) == (20, -20)
    assert rec.odometry == (600, -600)  # 3 steps x 0.1 s x 20 pulses / 10 ms
    assert robot.speed_commands == [(20, -20)] * 10 + [(0, 0)] and robot.stops == 1


def test_steps_limit_clamping_and_float_outputs() -> None:
    fc = FakeClock()
    robot = StaticRobot()
    res = run_loop(robot, constant(500.4, -90.6), period_s=0.05, steps=3, max_speed=60,
                   clock=fc.clock, sleep=fc.sleep)
    assert res.steps == 3
    assert robot.speed_commands == [(60, -60)] * 3 + [(0, 0)]
    robot = StaticRobot()
    run_loop(robot, constant(12.6, -3.4), period_s=0.05, steps=1, clock=fc.clock, sleep=fc.sleep)
    assert robot.speed_commands == [(13, -3), (0, 0)]


def test_overruns_are_counted_and_the_schedule_realigns() -> None:
    fc = FakeClock()
    robot = StaticRobot()

    def slow_sometimes(p: np.ndarray, l: np.ndarray) -> tuple[int, int]:
        n = len(robot.speed_commands)
        fc.t += 0.25 if n == 2 else 0.01  # step 2 takes 250 ms of a 100 ms period
        return 1, 1

    res = run_loop(robot, slow_sometimes, period_s=0.1, steps=6, clock=fc.clock, sleep=fc.sleep)
    assert res.overruns == 1 and [r.overrun for r in res.records].count(True) == 1
    assert res.records[2].overrun and res.max_busy_s == pytest.approx(0.25)
    ts = [r.t for r in res.records]
    assert ts == pytest.approx([0.0, 0.1, 0.2, 0.45, 0.55, 0.65])  # no catch-up burst
    assert robot.speed_commands[-1] == (0, 0)


def test_without_light_the_controller_gets_an_empty_array() -> None:
    fc = FakeClock()
    got = []

    def ctl(p: np.ndarray, l: np.ndarray) -> tuple[int, int]:
        got.append(l.shape)
        return 0, 0

    run_loop(StaticRobot(), ctl, period_s=0.1, steps=2, read_light=False, clock=fc.clock,
             sleep=fc.sleep)
    assert got == [(0,), (0,)]


def test_bad_arguments_are_user_errors() -> None:
    robot = StaticRobot()
    with pytest.raises(UserError):
        run_loop(robot, constant(0, 0), period_s=0)
    with pytest.raises(UserError):
        run_loop(robot, constant(0, 0), period_s=0.1, max_speed=200)


class FailingStopRobot(StaticRobot):
    def stop(self) -> None:
        self.stops += 1
        raise RuntimeError("stop failed")


def test_stop_failure_is_noted_on_the_primary_error() -> None:
    fc = FakeClock()

    def boom(p: np.ndarray, l: np.ndarray) -> tuple[int, int]:
        raise ValueError("controller bug")

    robot = FailingStopRobot()
    with pytest.raises(ValueError, match="controller bug") as exc:
        run_loop(robot, boom, period_s=0.1, steps=5, clock=fc.clock, sleep=fc.sleep)
    assert robot.stops == 1
    assert any("robot.stop() also failed" in n for n in exc.value.__notes__)
    with pytest.raises(RuntimeError, match="stop failed"):
        run_loop(robot, constant(1, 1), period_s=0.1, steps=1, clock=fc.clock, sleep=fc.sleep)


def test_nan_controller_output_stops_the_robot() -> None:
    fc = FakeClock()
    robot = StaticRobot()
    with pytest.raises(ValueError, match="NaN"):
        run_loop(robot, constant(float("nan"), 0), period_s=0.1, steps=3, clock=fc.clock,
                 sleep=fc.sleep)
    assert robot.stops == 1 and robot.speeds == (0, 0)


class SelfInterruptingStopRobot(StaticRobot):
    """Ctrl-C pressed a second time while the stop is being sent."""

    completed = False

    def stop(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        super().stop()
        self.completed = True


def test_a_second_ctrl_c_during_stop_is_deferred_until_the_stop_is_sent() -> None:
    fc = FakeClock()
    robot = SelfInterruptingStopRobot()
    with pytest.raises(KeyboardInterrupt):
        run_loop(robot, constant(5, 5), period_s=0.1, steps=2, clock=fc.clock, sleep=fc.sleep)
    assert robot.completed and robot.speeds == (0, 0)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


# -- on the emulator, over a real pty ----------------------------------------------------------


def test_normal_end_stops_the_robot_on_the_wire() -> None:
    robot = StaticRobot()
    emu, client, sr = serial_setup(robot)
    with emu, client:
        res = run_loop(sr, constant(30, -30), period_s=0.04, steps=5)
        assert res.steps == 5
        assert emu.commands() == ["N", "O", "D,30,-30"] * 5 + ["D,0,0"]
        assert robot.speeds == (0, 0)
        assert res.elapsed_s == pytest.approx(0.2, abs=0.05)
        assert res.overruns == 0 and res.max_busy_s < 0.04


def test_controller_exception_stops_the_robot_on_the_wire() -> None:
    robot = StaticRobot()
    emu, client, sr = serial_setup(robot)
    calls = []

    def ctl(p: np.ndarray, l: np.ndarray) -> tuple[int, int]:
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("controller exploded")
        return 40, 40

    with emu, client:
        with pytest.raises(RuntimeError, match="exploded"):
            run_loop(sr, ctl, period_s=0.04, duration_s=5.0)
        assert emu.last_command() == "D,0,0" and robot.speeds == (0, 0)
        assert "D,40,40" in emu.commands()


def test_serial_stall_stops_the_robot_once_it_answers_again() -> None:
    robot = StaticRobot()
    emu, client, sr = serial_setup(robot, timeout=0.05, retries=1, stop_deadline_s=1.0,
                                   faults=Faults(stall_after=7, stall_seconds=0.3))
    with emu, client:
        with pytest.raises(KheperaTimeout, match="no reply to 'O'"):
            run_loop(sr, constant(25, 25), period_s=0.04, duration_s=5.0)
        assert emu.last_command() == "D,0,0"
        assert robot.speeds == (0, 0)  # the repeated stop got through after the stall


def test_persistent_stall_still_sends_stop_and_says_so() -> None:
    robot = StaticRobot()
    emu, client, sr = serial_setup(robot, timeout=0.05, retries=1, stop_deadline_s=0.2,
                                   faults=Faults(stall_after=4, stall_seconds=30.0))
    with emu, client:
        with pytest.raises(KheperaTimeout) as exc:
            run_loop(sr, constant(25, 25), period_s=0.04, duration_s=5.0)
        assert emu.last_command() == "D,0,0"
        assert robot.speeds == (25, 25)  # the robot never heard it: the error says so
        assert any("may still be moving" in n for n in exc.value.__notes__)


CHILD = textwrap.dedent(
    """
    import sys
    from ens3_mj.transfer.loop import run_loop
    from ens3_mj.transfer.protocol import KheperaClient
    from ens3_mj.transfer.serial_robot import SerialRobot

    robot = SerialRobot(KheperaClient(sys.argv[1], baud=38400))

    def on_step(rec):
        if rec.step == 3:
            print("running", flush=True)

    try:
        run_loop(robot, lambda p, l: (50, 50), period_s=0.04, duration_s=30.0, on_step=on_step)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
        sys.exit(130)
    sys.exit(3)
    """
)


def test_sigint_stops_the_robot_from_another_process() -> None:
    robot = StaticRobot()
    with KheperaEmulator(robot, baud=38400) as emu:
        env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        proc = subprocess.Popen([sys.executable, "-c", CHILD, emu.port], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            ready, _, _ = select.select([proc.stdout], [], [], 15.0)
            assert ready, "child loop did not start"
            assert proc.stdout.readline().strip() == "running"
            assert robot.speeds == (50, 50)
            os.kill(proc.pid, signal.SIGINT)
            out, err = proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert proc.returncode == 130, err
        assert out.strip() == "interrupted"
        assert emu.last_command() == "D,0,0"
        assert robot.speeds == (0, 0)
