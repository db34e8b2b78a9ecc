"""The kernels' machine code, compiled once and shipped: a fresh checkout's first tick loads it.

numba keeps a kernel's machine code in its on-disk cache, one index file per kernel (which
signatures, for which CPU, of which source) and one data file per signature. Two things tie a
cache to a machine, and neither needs to: the CPU it was compiled for (numba compiles for the
host's own model and features by default) and the folder it lives in. So the runtime has numba
compile for a generic x86-64 (``NUMBA_CPU_NAME=generic``, set by ``fsmlang`` before numba loads,
unless the user set it): the kernels are scalar loops, and measured no slower so
(docs/performance.md); and the index and data files of the kernels that
``prebuild.txt`` lists live in the ``compiled/`` folder beside this module, written by
``benchmarks/record_prebuild.py``. Before the first tick :func:`seed` copies each kernel's
files into numba's cache for this checkout (wherever numba's own rules put it: ``__pycache__``
beside the source, or ``NUMBA_CACHE_DIR``) where that holds nothing fresh for the kernel, and
numba loads them as it loads any cache of its own.

numba itself decides whether they fit: its index carries numba's version, a hash of the
kernel's source file and, per signature, the CPU and a hash of the kernel's bytecode. Shipped
files of another numba, of a kernel changed since they were written, or for another platform
(the files are for x86-64 Linux, CPython 3.11) are simply not used: the kernel compiles, on
every core (``prebuild``), as without them. The bits are the same either way: the same
compiler, the same code, for the same CPU model (tests/test_prebuild.py checks that the
shipped files are those of the current sources).
"""

from __future__ import annotations

import os
import shutil
import sys
import uuid
from pathlib import Path

SHIPPED = Path(__file__).with_name("compiled")
"""The shipped index and data files, named as numba names them (``messages.pair_csr-60.py311.nbi``)."""

GENERIC = "generic"
"""The CPU model numba compiles for in the runtime (``NUMBA_CPU_NAME``), and the shipped files were."""

MADE = SHIPPED / "made.txt"
"""What the shipped files were compiled with (:func:`made_for`), one line."""

enabled = os.environ.get("FSMLANG_SHIPPED_KERNELS", "1") != "0"
"""False (``FSMLANG_SHIPPED_KERNELS=0``): nothing is copied, every kernel compiles as on a
platform without shipped files (``benchmarks/cold_start.py --compile`` times that)."""


def made_for() -> str:
    """This process's numba, Python and platform, as :data:`MADE` records them: the files fit
    only where these are the same (numba checks its version and the CPU itself)."""
    import platform

    import numba

    return (f"numba {numba.__version__}, CPython {sys.version_info[0]}.{sys.version_info[1]}, "
            f"{platform.machine()} {platform.system()}")


def fits() -> bool:
    """Whether the shipped files were compiled for this numba, Python and platform."""
    try:
        return MADE.read_text().split("\n")[0].strip() == made_for()
    except OSError:
        return False


def _index(dispatcher):
    """numba's cache of ``dispatcher`` here: (its index file, its cache folder, its file name
    base); None where it has none (a kernel not cached, or another numba's cache layout)."""
    cache = getattr(dispatcher, "_cache", None)
    try:
        return cache._cache_file, Path(cache._impl.locator.get_cache_path()), cache._impl.filename_base
    except AttributeError:
        return None


def _shipped_overloads(base: str, stamp) -> dict:
    """The shipped index of the kernel whose files are named ``base``: its signatures' data
    files, or none where it is missing or not for this numba and this source (``stamp``)."""
    from numba.core.caching import IndexDataCacheFile

    return IndexDataCacheFile(str(SHIPPED), base, stamp)._load_index()


def _copy(source: Path, target: Path) -> None:
    """``source`` to ``target`` through a temporary name: a process loading the cache never
    reads half a file, and processes seeding at once do not clash."""
    temporary = target.with_name(f"{target.name}.{uuid.uuid4().hex[:12]}.tmp")
    shutil.copyfile(source, temporary)
    os.replace(temporary, target)


def _caches(dispatchers):
    """numba's cache here of each distinct one of ``dispatchers`` that has one (:func:`_index`)."""
    for dispatcher in {id(d): d for d in dispatchers}.values():
        found = _index(dispatcher)
        if found is not None:
            yield found


def _copy_kernel(overloads: dict, base: str, source: Path, target: Path) -> None:
    """A kernel's files from folder to folder: the data files its index names, then the index."""
    for name in sorted(set(overloads.values())):
        _copy(source / name, target / name)
    _copy(source / f"{base}.nbi", target / f"{base}.nbi")


def seed(dispatchers) -> int:
    """Copy the shipped files of each of ``dispatchers`` (numba's) into numba's cache here,
    where that has no fresh index for it; returns how many kernels it seeded. A kernel whose
    cache here is fresh keeps it (numba adds what it compiles); one whose shipped files do not
    fit is left to compile."""
    if not enabled or not SHIPPED.is_dir():
        return 0
    seeded = 0
    for here, folder, base in _caches(dispatchers):
        try:
            if here._load_index():  # numba's cache here holds this kernel, fresh
                continue
            overloads = _shipped_overloads(base, here._source_stamp)
            if not overloads:
                continue
            _copy_kernel(overloads, base, SHIPPED, folder)
        except (OSError, ValueError, EOFError):  # a folder we may not write, a torn file: compile
            continue
        seeded += 1
    return seeded


def write(dispatchers) -> int:
    """Replace the shipped files with those of ``dispatchers`` in numba's cache here (the
    recorder's, just compiled with an empty cache): returns how many kernels it wrote. Refuses
    a cache compiled for this machine's own CPU, which no other machine would load."""
    from numba.core.registry import cpu_target

    cpu = cpu_target.target_context.codegen().magic_tuple()[1]
    if cpu != GENERIC:
        raise RuntimeError(f"numba compiles for this machine's CPU ({cpu}), not for a generic one: "
                           "unset NUMBA_CPU_NAME (or set it to generic) and run again")
    if SHIPPED.is_dir():
        shutil.rmtree(SHIPPED)
    SHIPPED.mkdir()
    written = 0
    for here, folder, base in _caches(dispatchers):
        overloads = here._load_index()
        if overloads:  # compiled in the recorder's runs
            _copy_kernel(overloads, base, folder, SHIPPED)
            written += 1
    MADE.write_text(made_for() + "\n")
    return written


def index_key(dispatcher, sig):
    """The key numba's cache index files ``dispatcher``'s machine code for the argument types
    ``sig`` under (the signature, the CPU, the bytecode's hash), as a call looks it up."""
    return dispatcher._cache._index_key(tuple(sig), dispatcher.targetctx.codegen())


def holds(dispatcher, sig) -> bool:
    """Whether the shipped files hold ``dispatcher``'s machine code for the argument types
    ``sig``, for this numba, the kernel's current source and the generic CPU."""
    found = _index(dispatcher)
    if found is None:
        return False
    here, _, base = found
    key = index_key(dispatcher, sig)
    return key[1][1] == GENERIC and key in _shipped_overloads(base, here._source_stamp)
