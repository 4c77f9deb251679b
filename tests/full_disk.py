"""A file that fills up, as a full disk does: a write past `capacity` bytes, or any write after
`after_flushes` flushes, writes what fits and raises ENOSPC. Tests put it where the recorder
opens its file."""
from __future__ import annotations

import builtins
import errno
import os


class FullDiskFile:
    def __init__(self, path, capacity: int | None = None, after_flushes: int | None = None):
        self._f = builtins.open(path, "wb")    # noqa: SIM115 - closed by close()
        self.left = capacity
        self.flushes_left = after_flushes

    def write(self, data) -> int:
        data = bytes(data)
        if self.flushes_left == 0:
            self.left = 0
        if self.left is not None and len(data) > self.left:
            self._f.write(data[:self.left])
            self._f.flush()
            self.left = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        if self.left is not None:
            self.left -= len(data)
        return self._f.write(data)

    def flush(self) -> None:
        self._f.flush()
        if self.flushes_left:
            self.flushes_left -= 1

    def __getattr__(self, name):                # close, tell, seekable...
        return getattr(self._f, name)


def full_disk_open(capacity: int | None = None, after_flushes: int | None = None):
    """A stand-in for `open` that gives a FullDiskFile for binary writes."""

    def fake_open(path, mode="r", *args, **kwargs):
        if "w" in mode and "b" in mode:
            return FullDiskFile(path, capacity, after_flushes)
        return builtins.open(path, mode, *args, **kwargs)

    return fake_open
