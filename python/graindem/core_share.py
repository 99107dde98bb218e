"""The cores each running run of a local campaign may use, kept in a small file.

A local campaign starts one single-threaded worker process per core, each engine on its share
of the cores. When a stage's last runs are all that is left, cores fall idle: the campaign then
writes a larger share, and the runs still going read it between their chunks and take more
threads (results do not depend on the thread count). The file is named to the workers by
the environment variable GRAINDEM_CORE_SHARE.
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

__all__ = ["CoreShare", "current_share"]

ENV = "GRAINDEM_CORE_SHARE"


class CoreShare:
    """The writing side: `cores` of the machine spread over the runs going."""

    def __init__(self, cores: int, initial: int):
        if not (isinstance(cores, int) and cores >= 1):
            raise ValueError(f"cores = {cores!r} must be an integer >= 1")
        fd, name = tempfile.mkstemp(prefix="graindem-cores-", suffix=".txt")
        os.close(fd)
        self.path, self.cores, self._written = Path(name), cores, None
        self._write(initial)

    def spread(self, running: int) -> int:
        """Each of `running` runs gets an equal share of the cores (at least one); returns it."""
        share = max(1, self.cores // max(1, running))
        if share != self._written:
            self._write(share)
        return share

    def _write(self, share: int) -> None:
        # Written beside and renamed over it: a reader sees the old number or the new, whole.
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(str(share), encoding="ascii")
        os.replace(tmp, self.path)
        self._written = share

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


_last_read: dict = {"path": None, "at": 0.0, "share": None}


def current_share(min_interval: float = 0.25) -> int | None:
    """The reading side: this process's share of the cores, or None outside a local campaign
    (or if the file cannot be read). The file is read at most every `min_interval` s."""
    path = os.environ.get(ENV)
    if not path:
        return None
    now = time.monotonic()
    if path != _last_read["path"] or now - _last_read["at"] >= min_interval:
        try:
            share = int(Path(path).read_text(encoding="ascii"))
        except (OSError, ValueError):
            share = 0
        _last_read.update(path=path, at=now, share=share if share >= 1 else None)
    return _last_read["share"]
