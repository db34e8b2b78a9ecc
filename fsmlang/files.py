"""Reading what a user names: regular files only, and never more than a limit.

A FIFO or a device is refused before it is opened (opening a FIFO would wait for a writer; a
device like /dev/zero never ends), and at most ``limit + 1`` bytes are read, so an oversized
file is known without reading it whole.
"""

from __future__ import annotations

import os
import stat


class NotReadable(OSError):
    """Not a regular file, or larger than the limit (``strerror`` says which)."""


def read_bytes(path: str | os.PathLike, limit: int) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes. Raises OSError (NotReadable for
    a non-regular or oversized file) or ValueError (a NUL byte in the path)."""
    if not stat.S_ISREG(os.stat(path).st_mode):
        raise NotReadable(0, "not a regular file")
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):  # swapped since: refuse it too
            raise NotReadable(0, "not a regular file")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise NotReadable(0, f"larger than {limit:,} bytes")
    return data
