"""Progress bars for long work (tqdm): shown on a terminal, silent otherwise.

A bar goes to stderr and is cleared when its work ends (`leave=False`), so a command's own
lines (a generation's summary, a report's path) stay as they were; piped or redirected
output (a log file, CI, the tests) gets no bar at all. ENS3_MJ_PROGRESS=1 forces bars on,
=0 off.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")


def enabled() -> bool:
    """Bars are drawn: on a terminal (stdout and stderr), unless ENS3_MJ_PROGRESS says."""
    forced = os.environ.get("ENS3_MJ_PROGRESS", "")
    if forced in ("0", "1"):
        return forced == "1"
    try:
        return sys.stderr.isatty() and sys.stdout.isatty()
    except (AttributeError, ValueError):  # closed or replaced streams
        return False


class _Silent:
    """What `bar` gives when bars are off: the same calls, no output."""

    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass

    def set_postfix_str(self, s: str) -> None:
        pass

    def __enter__(self) -> _Silent:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def bar(total: int | None, desc: str, unit: str = "it") -> Any:
    """A progress bar of `total` steps (a tqdm, or a silent stand-in off a terminal)."""
    if not enabled():
        return _Silent()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, leave=False, dynamic_ncols=True,
                file=sys.stderr, smoothing=0.1)


def track(items: Iterable[T], desc: str, unit: str = "it", total: int | None = None
          ) -> Iterator[T]:
    """`items`, with a bar advancing as each is taken."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    with bar(total, desc, unit) as b:
        for item in items:
            yield item
            b.update(1)


def echo(line: str, err: bool = False) -> None:
    """Print a line above any bar that is drawn (tqdm.write), or plainly when bars are off."""
    stream = sys.stderr if err else sys.stdout
    if enabled():
        from tqdm import tqdm

        tqdm.write(line, file=stream)
        stream.flush()
    else:
        print(line, file=stream, flush=True)
