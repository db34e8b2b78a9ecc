"""fsmlang: swarm-robot controllers as data.

The front door is :func:`load`: a behaviour's file (or its text) to its validated
:class:`~fsmlang.model.StateGraph`, or a :class:`LoadError` carrying the diagnostics. The
pipeline behind it, one module a stage: ``parser`` (text -> syntax tree), ``includes`` (the
files a behaviour includes), ``builder`` with ``expressions`` (names resolved, expressions
typed, the message laid out), ``checks`` (structural lints), ``model`` (the StateGraph).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

# The same run on every x86-64 machine: numpy's float64 exp, log, arctan2, power ... loops for
# AVX2 and AVX-512 round differently in the last bit from its baseline (x86-64-v2) ones, and a
# swarm amplifies one bit into another run. So numpy keeps to its baseline loops unless the user
# chose otherwise; it reads this once, when it is first imported (docs/install.md).
os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", "X86_V3 X86_V4")
# And numba compiles the runtime's kernels for a generic x86-64, not for this machine's own CPU
# model: the machine code shipped in runtime/sim/kernels/compiled/ then loads on any machine,
# and a fresh checkout's first tick comes without compiling (runtime/sim/kernels/shipped.py;
# measured no slower: docs/performance.md). Read once, when numba is first imported.
os.environ.setdefault("NUMBA_CPU_NAME", "generic")

from fsmlang.errors import FsmlangError, LoadError, ReadError, UsageError


def _numpy_unpinned() -> list[str]:
    """The CPU features numpy runs its loops with although NPY_DISABLE_CPU_FEATURES turns them
    off: numpy was imported before this module set it (a script or notebook that imports
    numpy first), so its runs differ from the command line's with the same seed."""
    import sys

    if "numpy" not in sys.modules:
        return []
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # another numpy: nothing to compare
        return []
    return [f for f in os.environ["NPY_DISABLE_CPU_FEATURES"].replace(",", " ").split() if features.get(f)]


if _numpy_unpinned():
    import warnings

    warnings.warn("numpy was imported before fsmlang, with its AVX2/AVX-512 loops: runs will not "
                  "match `fsmlang simulate`'s bits for the same seed; import fsmlang (or runtime) "
                  "before numpy, or set NPY_DISABLE_CPU_FEATURES=\"X86_V3 X86_V4\" before Python "
                  "starts (docs/install.md)", RuntimeWarning, stacklevel=2)

if TYPE_CHECKING:
    from fsmlang.model import StateGraph

__version__ = "0.1.0"


def load(source: str | os.PathLike, path: str | None = None) -> StateGraph:
    """The StateGraph of a behaviour. ``source`` is a file's path, or the text of a controller
    (any string with a line break in it; ``path`` then names it in diagnostics). Raises
    :class:`LoadError` (``.diagnostics``: its errors) or :class:`ReadError` (a subclass: the
    file cannot be read)."""
    from fsmlang import builder

    if isinstance(source, os.PathLike) or "\n" not in source:
        name = os.fspath(source)
        if not os.path.exists(name):
            raise ReadError(f"{name}: no such file")
        if os.path.isdir(name):
            raise ReadError(f"{name}: is a directory; give .fsm files (e.g. {name}/*.fsm)")
        compiled = builder.load(name)
    else:
        name = path or "<text>"
        compiled = builder.load(name, source)
    if compiled.fragment:
        raise LoadError(f"{name} is a fragment; give the behaviour that includes it", exit_code=2)
    if not compiled.ok:
        errors = [d for d in compiled.diagnostics if d.severity == "error"]
        raise LoadError(f"{name} has {len(errors)} error{'s' * (len(errors) != 1)}; "
                        f"`fsmlang check {name}` lists every finding", errors, compiled.sources)
    return compiled.graph


__all__ = ["FsmlangError", "LoadError", "ReadError", "UsageError", "__version__", "load"]
