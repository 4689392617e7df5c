"""KheperaClient against raw pty responders written here byte by byte (not the project's
emulator): replies split over several writes, lines cut short, echoes of another command. Each
ends in the right values or a clear KheperaError, and a robot that was driven is told D,0,0."""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from collections.abc import Callable

import pytest

from ens3_mj.transfer.protocol import KheperaClient, KheperaError, KheperaReplyError
from ens3_mj.transfer.serial_robot import SerialRobot

PROX = "n,1,2,3,4,5,6,7,8\r\n"


class RawResponder:
    """A pty whose far end answers each received line with `answer(line)`: a list of
    (bytes, delay before them) chunks; every line received is kept."""

    def __init__(self, answer: Callable[[str], list[tuple[bytes, float]]]) -> None:
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.port = os.ttyname(slave)
        self._slave = slave
        self.answer = answer
        self.lines: list[str] = []
        self._stop = False
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        buf = b""
        while not self._stop:
            try:
                if not select.select([self.master], [], [], 0.05)[0]:
                    continue
                buf += os.read(self.master, 256)
            except OSError:
                return
            while b"\r" in buf:  # the Khepera protocol: a command ends with CR
                line, buf = buf.split(b"\r", 1)
                text = line.decode("ascii", "replace").strip()
                if not text:
                    continue
                self.lines.append(text)
                for data, delay in self.answer(text):
                    time.sleep(delay)
                    os.write(self.master, data)

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2)
        os.close(self._slave)
        os.close(self.master)


@pytest.fixture
def raw():
    made = []

    def make(answer):
        r = RawResponder(answer)
        made.append(r)
        return r
    yield make
    for r in made:
        r.close()


def _ack(line: str) -> list[tuple[bytes, float]]:
    return [(line[0].lower().encode() + b"\r\n", 0.0)]


def test_a_reply_split_over_several_writes_is_one_reply(raw):
    def answer(line):
        if line == "N":  # three pieces, 20 ms apart: within the 0.3 s timeout
            return [(PROX[:5].encode(), 0.0), (PROX[5:12].encode(), 0.02),
                    (PROX[12:].encode(), 0.02)]
        return _ack(line)
    r = raw(answer)
    with KheperaClient(r.port, timeout=0.3, retries=1) as c:
        assert c.read_proximity().tolist() == [1, 2, 3, 4, 5, 6, 7, 8]
        assert c.stats.bad_replies == 0


def test_a_line_cut_short_is_retried_then_a_clear_error(raw):
    tries = []

    def answer(line):
        if line == "N":
            tries.append(line)
            return [(PROX[:9].encode(), 0.0)]  # no line end, ever
        return _ack(line)
    r = raw(answer)
    with KheperaClient(r.port, timeout=0.1, retries=2) as c:
        with pytest.raises(KheperaError) as exc:
            c.read_proximity()
    msg = str(exc.value)
    assert "incomplete reply" in msg and "'N'" in msg and r.port in msg, msg
    assert len(tries) == 3  # the first try and two retries


def test_an_answer_to_another_command_is_not_taken_for_this_one(raw):
    def answer(line):
        if line == "N":  # a robot stuck answering the previous command
            return [(b"d\r\n", 0.0)]
        return _ack(line)
    r = raw(answer)
    with KheperaClient(r.port, timeout=0.1, retries=1) as c:
        c.set_speeds(3, 3)
        with pytest.raises(KheperaReplyError) as exc:
            c.read_proximity()
    assert "expected a reply starting with 'n'" in str(exc.value)


def test_a_half_line_then_the_rest_late_does_not_shift_later_replies(raw):
    """The first N is answered half now, the rest after the timeout: the late half must not
    be read as the next command's reply."""
    count = [0]

    def answer(line):
        if line == "N":
            count[0] += 1
            if count[0] == 1:
                return [(PROX[:9].encode(), 0.0), (PROX[9:].encode(), 0.25)]
            return [(PROX.encode(), 0.0)]
        if line.startswith("E"):
            return [(b"e,5,-5\r\n", 0.0)]
        return _ack(line)
    r = raw(answer)
    with KheperaClient(r.port, timeout=0.1, retries=3) as c:
        assert c.read_proximity().tolist() == [1, 2, 3, 4, 5, 6, 7, 8]
        assert c.read_speeds() == (5, -5)
        assert c.read_proximity().tolist() == [1, 2, 3, 4, 5, 6, 7, 8]


def test_a_driven_robot_is_told_to_stop_when_its_replies_go_bad(raw):
    broken = [False]

    def answer(line):
        if line == "N" and broken[0]:
            return [(b"n,1,2\r", 0.0)]  # cut short for good
        if line == "N":
            return [(PROX.encode(), 0.0)]
        return _ack(line)
    r = raw(answer)
    with KheperaClient(r.port, timeout=0.05, retries=1) as c:
        robot = SerialRobot(c)
        robot.set_speeds(5, 5)
        broken[0] = True
        with pytest.raises(KheperaError):
            robot.read_proximity()
        robot.stop()
    assert r.lines[-1] == "D,0,0" and robot.stop_acknowledged is True
