"""Progress of long runs: a bar on a terminal, plain periodic lines otherwise (logs, CI)."""
from __future__ import annotations

import sys
import time


class Progress:
    """Reports `done` out of `total` units; redraws a bar on a TTY, else prints a line at most
    every `log_interval` seconds."""

    def __init__(self, total: int, label: str = "run", stream=None, log_interval: float = 10.0):
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.log_interval = log_interval
        self.start = time.monotonic()
        self._last_log = self.start

    def update(self, done: int, extra: str = "") -> None:
        now = time.monotonic()
        frac = min(done / self.total, 1.0)
        elapsed = now - self.start
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        text = f"{self.label}: {done}/{self.total} ({100 * frac:5.1f} %), {elapsed:7.1f} s elapsed, ~{eta:6.1f} s left"
        if extra:
            text += f", {extra}"
        if self.tty:
            width = 30
            bar = "#" * int(width * frac) + "-" * (width - int(width * frac))
            self.stream.write(f"\r[{bar}] {text}")
            self.stream.flush()
        elif now - self._last_log >= self.log_interval or done >= self.total:
            self.stream.write(text + "\n")
            self.stream.flush()
            self._last_log = now

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
