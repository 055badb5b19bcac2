"""Training progress for people: a tqdm bar on a terminal, plain lines in a log file.

A tqdm bar written to a file (a Slurm log, a joblib worker, ``nohup``) becomes hundreds of
``\\r`` updates on one line; ``lines`` prints one ordinary line every ``every_s`` seconds
instead, readable with ``tail -f``. ``auto`` picks the bar when stderr is a terminal.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

from infodist.config import progress_mode


class LineProgress:
    """``frames/total (pct) fps success eval`` lines at most every ``every_s`` seconds."""

    def __init__(
        self, total: int, initial: int, desc: str, stream: TextIO, every_s: float = 10.0
    ) -> None:
        self.total, self.n, self.desc, self.stream = total, initial, desc, stream
        self.every_s = every_s
        self._last = time.perf_counter()
        self._postfix: dict[str, str] = {}

    def update(self, frames: int) -> None:
        self.n += frames
        now = time.perf_counter()
        if now - self._last >= self.every_s or self.n >= self.total:
            self._last = now
            self._write()

    def set_postfix(self, postfix: dict[str, str], refresh: bool = False) -> None:
        self._postfix = dict(postfix)

    def _write(self) -> None:
        pct = 100.0 * self.n / self.total if self.total else 100.0
        extra = " ".join(f"{k}={v}" for k, v in self._postfix.items())
        self.stream.write(f"{self.desc}: {self.n}/{self.total} frames ({pct:.0f}%) {extra}\n")
        self.stream.flush()

    def close(self) -> None:
        pass


def make_progress(
    mode: object, total: int, initial: int, desc: str, stream: TextIO | None = None
) -> Any:
    """A tqdm bar, a :class:`LineProgress`, or None, for ``progress=mode``."""
    stream = stream or sys.stderr
    mode = progress_mode(mode)
    if mode == "auto":
        mode = "bar" if getattr(stream, "isatty", lambda: False)() else "lines"
    if mode == "off":
        return None
    if mode == "lines":
        return LineProgress(total, initial, desc, stream)
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit="frames",
        unit_scale=True,
        dynamic_ncols=True,
        desc=desc,
        file=stream,
    )
