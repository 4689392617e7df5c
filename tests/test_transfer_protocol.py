"""KheperaClient against KheperaEmulator over a real pty: real bytes, real timing, real faults."""

from __future__ import annotations

import statistics
import time

import numpy as np
import pytest
import serial

from ens3_mj.errors import UserError
from ens3_mj.transfer.emulator import Faults, KheperaEmulator, StaticRobot
from ens3_mj.transfer.interface import Robot
from ens3_mj.transfer.protocol import (
    KheperaClient,
    KheperaCommandError,
    KheperaError,
    KheperaPortError,
    KheperaReplyError,
    KheperaTimeout,
    MotionStatus,
    link_seconds,
    round_trip_seconds,
)
from ens3_mj.transfer.serial_robot import SerialRobot

PROX = [0, 1, 22, 333, 1023, 512, 7, 99]
LIGHT = [500, 480, 50, 123, 499, 0, 1023, 250]


@pytest.fixture
def robot() -> StaticRobot:
    return StaticRobot(proximity=PROX, light=LIGHT)


def make(robot: StaticRobot, timeout: float = 0.3, retries: int = 3, baud: int = 38400,
         **emu_kw: object) -> tuple[KheperaEmulator, KheperaClient]:
    emu = KheperaEmulator(robot, baud=baud, **emu_kw)  # type: ignore[arg-type]
    emu.start()
    client = KheperaClient(emu.port, baud=baud, timeout=timeout, retries=retries)
    return emu, client


@pytest.fixture
def link(robot: StaticRobot):
    emu, client = make(robot)
    yield emu, client
    client.close()
    emu.stop()


def count(emu: KheperaEmulator, line: str) -> int:
    return sum(1 for c in emu.commands() if c == line)


# -- every command ----------------------------------------------------------------------------


def test_every_command_round_trips(link, robot: StaticRobot) -> None:
    emu, c = link
    assert c.versions() == ("5.02", "ens3mj")
    prox = c.read_proximity()
    assert prox.dtype.kind == "i" and prox.tolist() == PROX
    assert c.read_light().tolist() == LIGHT
    c.set_speeds(12, -127)
    assert robot.speeds == (12, -127)
    assert c.read_speeds() == (12, -127)
    c.set_speeds(0, 0)
    c.set_position(-5000, 2**31 - 1)
    assert c.read_position() == (-5000, 2**31 - 1)
    c.set_led(1, 1)
    c.set_led(0, 2)
    assert emu.leds == [True, True]
    c.set_led(1, 0)
    assert emu.leds == [True, False]
    assert c.motion_status() == MotionStatus(1, 0, 0, 1, 0, 0)
    c.set_speed_pid(3800, 800, 100)
    assert emu.speed_pid == (3800, 800, 100)
    c.set_profile(20, 64, 21, 65)
    assert emu.profile == (20, 64, 21, 65)
    assert c.command("E", fields=2, integers=True) == ["0", "0"]
    assert emu.commands() == [
        "B", "N", "O", "D,12,-127", "E", "D,0,0", "G,-5000,2147483647", "H", "L,1,1", "L,0,2",
        "L,1,0", "K", "A,3800,800,100", "J,20,64,21,65", "E",
    ]
    assert c.stats.timeouts == 0 and c.stats.bad_replies == 0


def test_emulator_framing_lf_cr_and_empty_lines(robot: StaticRobot) -> None:
    """The emulator takes CR or LF terminators and ignores empty lines, like the BIOS."""
    with KheperaEmulator(robot) as emu:
        with serial.Serial(emu.port, 38400, stopbits=2, timeout=0.5) as ser:
            ser.write(b"\n\r\nN\nB\r\r\nX\rD,1\r")
            lines = [ser.read_until(b"\n") for _ in range(4)]
    assert lines == [
        b"n," + ",".join(map(str, PROX)).encode() + b"\r\n",
        b"b,5.02,ens3mj\r\n",
        b"z,Unknown command\r\n",
        b"z,Protocol error\r\n",
    ]
    assert emu.commands() == ["N", "B", "X", "D,1"]


def test_serial_robot_implements_robot_and_clamps(link, robot: StaticRobot) -> None:
    emu, c = link
    sr = SerialRobot(c, max_speed=50)
    assert isinstance(sr, Robot)
    sr.set_speeds(300, -300.4)  # type: ignore[arg-type]
    assert emu.last_command() == "D,50,-50"
    assert sr.read_speeds() == (50, -50)
    sr.set_odometry(10, 20)
    left, right = sr.read_odometry()  # wheels turn at +-50 pulses / 10 ms: counters move
    assert left >= 10 and right <= 20
    assert sr.read_proximity().tolist() == PROX and sr.read_light().tolist() == LIGHT
    sr.stop()
    assert emu.last_command() == "D,0,0" and robot.speeds == (0, 0)
    assert sr.link_baud == 38400


# -- errors from the robot and from the caller ------------------------------------------------


def test_z_replies_raise_command_error_and_link_recovers(link) -> None:
    emu, c = link
    with pytest.raises(KheperaCommandError, match="Unknown command") as exc:
        c.command("X")
    assert exc.value.robot_text == "Unknown command"
    with pytest.raises(KheperaCommandError, match="Protocol error"):
        c.command("D", 1)  # wrong argument count
    with pytest.raises(KheperaCommandError, match="Protocol error"):
        c.command("D", 500, 0)  # out of range
    with pytest.raises(KheperaCommandError, match="Protocol error"):
        c.command("L", 3, 1)  # no such LED
    assert count(emu, "X") == 1  # z, is an answer, not noise: not retried
    assert c.read_proximity().tolist() == PROX


def test_client_validates_arguments(link) -> None:
    emu, c = link
    with pytest.raises(ValueError, match="-127..127"):
        c.set_speeds(128, 0)
    with pytest.raises(TypeError):
        c.set_speeds(1.5, 0)  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        c.set_speeds(True, 0)
    with pytest.raises(ValueError):
        c.command("1")
    c.set_speeds(np.int64(5), np.int32(-5))  # numpy integers are integers
    assert emu.commands() == ["D,5,-5"]


def test_open_missing_port_is_a_user_error() -> None:
    with pytest.raises(KheperaPortError, match="/dev/does-not-exist") as exc:
        KheperaClient("/dev/does-not-exist")
    assert isinstance(exc.value, UserError) and isinstance(exc.value, KheperaError)


def test_wraps_an_open_port_object_and_leaves_it_open(robot: StaticRobot) -> None:
    with KheperaEmulator(robot) as emu:
        ser = serial.Serial(emu.port, 38400, stopbits=serial.STOPBITS_TWO, timeout=1.0)
        with KheperaClient(ser, timeout=0.2) as c:
            assert c.read_speeds() == (0, 0)
            assert ser.timeout == 0.2
        assert ser.is_open
        ser.close()


# -- faults: transient ones are ridden out, persistent ones end in a clear error -------------


def _first_replies(n: int, replacement: str):
    """A Faults.rewrite hook that replaces the first `n` replies, then behaves."""
    seen = [0]

    def rewrite(line: str, reply: str) -> str:
        seen[0] += 1
        return replacement if seen[0] <= n else reply

    return rewrite


def test_wrong_letter_transient_is_retried(robot: StaticRobot) -> None:
    emu, c = make(robot, timeout=0.1, faults=Faults(rewrite=_first_replies(2, "h,1,2")))
    with emu, c:
        assert c.read_proximity().tolist() == PROX
        assert count(emu, "N") == 3 and c.stats.bad_replies == 2


def test_wrong_letter_persistent_is_a_clear_error(robot: StaticRobot) -> None:
    emu, c = make(robot, timeout=0.1, retries=2, faults=Faults(rewrite=lambda line, r: "h,1,2"))
    with emu, c:
        with pytest.raises(KheperaReplyError) as exc:
            c.read_proximity()
        msg = str(exc.value)
        assert "'N'" in msg and emu.port in msg and "h,1,2" in msg and "3 attempts" in msg
        assert "expected a reply starting with 'n'" in msg
        assert count(emu, "N") == 3


@pytest.mark.parametrize(
    "bad",
    ["n,1,2,3,4,5,6,7", "n,1,2,3,4,5,6,7,8,9", "n,1,2,3,4,5,6,7,99999", "n,1,2,3,4,5,6,7,x",
     "n,1,2,3,4,5,6,7,\xff8", "n 1,2,3,4,5,6,7,8"],
)
def test_malformed_replies_are_retried(robot: StaticRobot, bad: str) -> None:
    emu, c = make(robot, timeout=0.1, faults=Faults(rewrite=_first_replies(1, bad)))
    with emu, c:
        assert c.read_proximity().tolist() == PROX
        assert count(emu, "N") == 2


def test_dropped_replies_transient(robot: StaticRobot) -> None:
    emu, c = make(robot, timeout=0.05, retries=5, faults=Faults(drop_prob=0.3), seed=1)
    with emu, c:
        for i in range(15):
            c.set_speeds(i, -i)
            assert c.read_speeds() == (i, -i)
        assert emu.stats.dropped > 3
        assert c.stats.timeouts == emu.stats.dropped


def test_dropped_replies_persistent(robot: StaticRobot) -> None:
    emu, c = make(robot, timeout=0.05, retries=3, faults=Faults(drop_prob=1.0))
    with emu, c:
        t0 = time.monotonic()
        with pytest.raises(KheperaTimeout) as exc:
            c.read_light()
        dt = time.monotonic() - t0
        msg = str(exc.value)
        assert "no reply to 'O'" in msg and emu.port in msg and "4 attempts" in msg
        assert "baud rate" in msg
        assert count(emu, "O") == 4
        assert 0.2 <= dt < 0.6


def test_garbled_replies_transient(robot: StaticRobot) -> None:
    emu, c = make(robot, timeout=0.05, retries=5, faults=Faults(garble_prob=0.3), seed=2)
    with emu, c:
        for _ in range(12):
            assert c.read_proximity().tolist() == PROX
            assert c.read_position() == (0, 0)
            assert c.versions() == ("5.02", "ens3mj")
        assert emu.stats.garbled > 3
        assert c.stats.bad_replies + c.stats.timeouts >= emu.stats.garbled


def test_garbled_replies_persistent(robot: StaticRobot) -> None:
    emu, c = make(robot, timeout=0.05, retries=3, faults=Faults(garble_prob=1.0))
    with emu, c:
        with pytest.raises(KheperaReplyError, match="bad reply to 'N'"):
            c.read_proximity()
        assert count(emu, "N") == 4


def test_stall_is_ridden_out_when_short(robot: StaticRobot) -> None:
    emu, c = make(robot, timeout=0.05, retries=10,
                  faults=Faults(stall_after=2, stall_seconds=0.25))
    with emu, c:
        for _ in range(4):
            assert c.read_speeds() == (0, 0)
        assert emu.stats.stalled >= 3


def test_stall_longer_than_retries_is_a_timeout_then_recovers(robot: StaticRobot) -> None:
    emu, c = make(robot, timeout=0.05, retries=2,
                  faults=Faults(stall_after=2, stall_seconds=0.4))
    with emu, c:
        c.versions()
        c.versions()
        with pytest.raises(KheperaTimeout, match="no reply to 'E'"):
            c.read_speeds()
        assert emu.stats.stalled == 3
        time.sleep(0.4)
        assert c.read_speeds() == (0, 0)  # robot is back


def test_stale_input_is_drained_before_each_command(link) -> None:
    emu, c = link
    emu.inject(b"n,9,9,9,9,9,9,9,9\r\nROM of minirobot KHEPERA\r\n")
    time.sleep(0.02)
    assert c.read_proximity().tolist() == PROX
    assert c.stats.drained_bytes > 20
    assert c.stats.bad_replies == 0


def test_stale_lines_and_late_replies(robot: StaticRobot) -> None:
    """Left-over lines and replies that arrive after the client gave up never pose as replies."""
    emu, c = make(robot, timeout=0.05, retries=6, latency_s=0.03,
                  faults=Faults(stale_prob=0.3), seed=3)
    with emu, c:
        for i in range(10):
            c.set_speeds(i, i)
            assert c.read_proximity().tolist() == PROX
            assert c.read_speeds() == (i, i)
        assert emu.stats.stale > 3


def test_led_toggle_is_not_retried(robot: StaticRobot) -> None:
    emu, c = make(robot, timeout=0.05, retries=3, faults=Faults(drop_prob=1.0))
    with emu, c:
        with pytest.raises(KheperaTimeout, match="1 attempt "):
            c.set_led(0, 2)
        assert emu.commands() == ["L,0,2"]


# -- timing ------------------------------------------------------------------------------------


def test_link_model() -> None:
    assert link_seconds(9600, 43) == pytest.approx(43 * 11 / 9600)
    assert link_seconds(9600, 43) == pytest.approx(0.0493, abs=1e-4)
    assert round_trip_seconds(38400, ["N"]) == pytest.approx(45 * 11 / 38400)
    assert round_trip_seconds(38400, ["N", "O", "D"]) == pytest.approx(105 * 11 / 38400)
    assert round_trip_seconds(9600, ["D"], turnaround_s=0.001) == pytest.approx(
        15 * 11 / 9600 + 0.001)
    with pytest.raises(ValueError):
        round_trip_seconds(9600, ["Q"])


@pytest.mark.parametrize("baud", [9600, 38400])
def test_reply_timing_follows_the_wire(robot: StaticRobot, baud: int) -> None:
    emu, c = make(robot, baud=baud)
    with emu, c:
        times = []
        for _ in range(5):
            t0 = time.monotonic()
            c.read_proximity()
            times.append(time.monotonic() - t0)
        model = emu.reply_seconds("N", "n," + ",".join(map(str, PROX)))
        measured = statistics.median(times)
        assert model <= measured < model + 0.03, (measured, model)
