"""User-facing errors: one line, exit code 2, no traceback."""

from __future__ import annotations

import sys
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from typing import Any, NoReturn


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised where Ctrl-C would be: every long command stops the same way
    (its last checkpoint intact, one line saying how to resume), then exits 128 + signal."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        import signal

        return signal.Signals(self.signum).name


def stop_signals() -> AbstractContextManager[Any]:
    """SIGTERM and SIGHUP raise Terminated in the main thread while the block runs (the
    handlers that were there come back after it)."""
    import contextlib
    import signal
    import threading

    @contextlib.contextmanager
    def guard():
        if threading.current_thread() is not threading.main_thread():
            yield
            return

        def raise_(signum, _frame):
            raise Terminated(signum)

        old = {s: signal.signal(s, raise_) for s in (signal.SIGTERM, signal.SIGHUP)}
        try:
            yield
        finally:
            for s, h in old.items():
                signal.signal(s, h)

    return guard()


class UserError(Exception):
    """A mistake the user can fix (bad config, bad file, bad argument).

    The message must name the problem and the fix in one line.
    """


def fail(message: str) -> NoReturn:
    raise UserError(message)


def clip(text: str, width: int = 160) -> str:
    """`text` on one line, at most `width` characters, cut at a word boundary and marked with
    "…" (a library's message quoted in a one-line error never ends mid-word)."""
    import textwrap

    return textwrap.shorten(" ".join(str(text).split()), width=width, placeholder=" …")


Describe = Callable[[BaseException], "tuple[int, str | None] | None"]


def describe_error(exc: BaseException) -> tuple[int, str | None] | None:
    """The exit code and stderr line of the usual ways out of a command; None for an
    exception that is a bug (it keeps its traceback)."""
    if isinstance(exc, UserError):
        return 2, f"error: {exc}"
    if isinstance(exc, Terminated):
        return 128 + exc.signum, (f"stopped by {exc.name}; what was finished is kept (run "
                                  "folders, checkpoints): the same command continues")
    if isinstance(exc, KeyboardInterrupt):
        return 130, "interrupted"
    if isinstance(exc, BrokenPipeError):  # the reader went away (`| head`): stop quietly
        silence_stdout()
        return 141, None
    return None


def _print_err(line: str) -> None:
    print(line, file=sys.stderr)


def run_guarded(main: Callable[[list[str]], int | None], argv: list[str], *,
                guard: Callable[[], AbstractContextManager[Any]] = nullcontext,
                describe: Describe = describe_error,
                report: Callable[[str], None] = _print_err) -> int:
    """The one error runner of every command: run `main(argv)` inside `guard()` (e.g. signal
    handling) and turn how it ended into an exit code and at most one stderr line, through
    `describe` (the default: UserError -> 2, Ctrl-C -> 130, broken pipe -> 141; None from it
    re-raises). SystemExit passes through."""
    with guard():
        try:
            return main(argv) or 0
        except BaseException as exc:  # noqa: BLE001 - `describe` decides which are handled
            if isinstance(exc, SystemExit):
                raise
            handled = describe(exc)
            if handled is None:
                raise
            code, line = handled
            if line is not None:
                report(line)
            return code


_skip_exit_handlers = False


def skip_exit_handlers() -> None:
    """Ask run_cli to leave without the interpreter's exit handlers: a library whose handler
    would wait forever (Rerun's shutdown on a dead file writer) must not hang a command that
    has already said how it ended and kept its files."""
    global _skip_exit_handlers
    _skip_exit_handlers = True


def silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush cannot raise again."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    finally:
        os.close(devnull)


def run_cli(main: Callable[[list[str]], int | None], argv: list[str] | None = None) -> NoReturn:
    """Run a command-line entry point, turning UserError into a one-line message and exit 2;
    SIGTERM and SIGHUP stop it as Ctrl-C does (exit 143 / 129)."""
    code = run_guarded(main, sys.argv[1:] if argv is None else argv, guard=stop_signals)
    if _skip_exit_handlers:
        import os

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)
