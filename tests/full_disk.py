"""A file that fills up: writes past `capacity` bytes write what fits and raise ENOSPC, as a
full disk does. Tests put it where the recorder opens its file."""
from __future__ import annotations

import builtins
import errno
import os


class FullDiskFile:
    def __init__(self, path, capacity: int):
        self._f = builtins.open(path, "wb")    # noqa: SIM115 - closed by close()
        self.left = capacity

    def write(self, data) -> int:
        data = bytes(data)
        if len(data) > self.left:
            self._f.write(data[:self.left])
            self._f.flush()
            self.left = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.left -= len(data)
        return self._f.write(data)

    def __getattr__(self, name):                # flush, close, tell, seekable...
        return getattr(self._f, name)


def full_disk_open(capacity: int):
    """A stand-in for `open` that gives a FullDiskFile for binary writes."""

    def fake_open(path, mode="r", *args, **kwargs):
        if "w" in mode and "b" in mode:
            return FullDiskFile(path, capacity)
        return builtins.open(path, mode, *args, **kwargs)

    return fake_open
