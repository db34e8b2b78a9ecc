"""Kernels compiled twice, serial and threaded: threads pay off only for big swarms.
"""

from __future__ import annotations

import functools
import types

import numba

PARALLEL_MIN_ROBOTS = 4096


PARALLEL_MIN_PAIRS = 65536


def _threaded(size_arg: int, min_size: int):
    """Compile a ``prange`` kernel twice, threaded and serial (``prange`` as ``range``), and
    call the threaded one only when ``args[size_arg]`` has at least ``min_size`` rows and numba
    has more than one thread. Both give the same bits."""

    def wrap(fn):
        serial_py = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_serial",
                                       fn.__defaults__, fn.__closure__)
        serial_py.__qualname__ = fn.__qualname__ + "_serial"
        serial_py.__module__ = fn.__module__
        serial = numba.njit(cache=True)(serial_py)
        threaded = numba.njit(cache=True, parallel=True)(fn)

        @functools.wraps(fn)
        def call(*args):
            if args[size_arg].shape[0] >= min_size and numba.get_num_threads() > 1:
                return threaded(*args)
            return serial(*args)

        call.serial, call.threaded = serial, threaded
        return call

    return wrap
