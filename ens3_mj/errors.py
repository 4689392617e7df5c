"""User-facing errors: one line, exit code 2, no traceback."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import NoReturn


class UserError(Exception):
    """A mistake the user can fix (bad config, bad file, bad argument).

    The message must name the problem and the fix in one line.
    """


def fail(message: str) -> NoReturn:
    raise UserError(message)


def run_cli(main: Callable[[list[str]], int | None], argv: list[str] | None = None) -> NoReturn:
    """Run a command-line entry point, turning UserError into a one-line message and exit 2."""
    args = sys.argv[1:] if argv is None else argv
    try:
        code = main(args)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    except BrokenPipeError:  # the reader went away (`| head`): stop quietly, as SIGPIPE would
        from .cli import silence_stdout

        silence_stdout()
        sys.exit(141)
    sys.exit(code or 0)
