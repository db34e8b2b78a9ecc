"""The parser's table cache runs no one else's code: it lives in this user's private folder.

Lark unpickles a cache file before checking it, so a file that someone else could write is a way
to run code as the next fsmlang user. Each test parses in a fresh process (the cache is read once
per process) with its own temporary directory and cache home.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX permissions")

PARSE = "from fsmlang.parser import parse; parse('behavior b\\nstate A initial {\\n  led red\\n}\\n', 'x.fsm')"


class _Planted:
    """A pickle that makes a folder when loaded: the mark of code run from a cache file."""

    def __init__(self, mark: Path):
        self.mark = mark

    def __reduce__(self):
        return (os.mkdir, (str(self.mark),))


def _plant(path: Path, mark: Path) -> None:
    path.write_bytes(b"0" * 64 + b"\n" + pickle.dumps(_Planted(mark)) + pickle.dumps(_Planted(mark)))


def _parse_in_fresh_process(tmp: Path, cache_home: Path) -> None:
    env = {**os.environ, "TMPDIR": str(tmp), "XDG_CACHE_HOME": str(cache_home)}
    subprocess.run([sys.executable, "-c", PARSE], env=env, check=True, timeout=60)


def _cache_path(cache_home: Path) -> Path:
    env = {**os.environ, "XDG_CACHE_HOME": str(cache_home)}
    out = subprocess.run([sys.executable, "-c", "from fsmlang.parser import cache_file; print(cache_file())"],
                         env=env, check=True, capture_output=True, text=True, timeout=60)
    return Path(out.stdout.strip())


def test_the_cache_is_kept_in_a_private_folder_and_never_in_the_temporary_directory(tmp_path):
    tmp, home = tmp_path / "tmp", tmp_path / "home"
    tmp.mkdir()
    _parse_in_fresh_process(tmp, home)
    assert list(tmp.iterdir()) == []  # Lark's default: a predictable name here
    folder = home / "fsmlang"
    assert folder.stat().st_mode & 0o777 == 0o700
    (cached,) = folder.iterdir()
    assert cached.stat().st_size > 1000
    _parse_in_fresh_process(tmp, home)  # and it is read back without complaint
    assert list(folder.iterdir()) == [cached]


@pytest.mark.parametrize("opening", ["folder", "home"])
def test_a_cache_someone_else_can_write_is_never_loaded(tmp_path, opening):
    tmp, home, mark = tmp_path / "tmp", tmp_path / "home", tmp_path / "ran"
    tmp.mkdir()
    path = _cache_path(home)
    _plant(path, mark)
    (path.parent if opening == "folder" else home).chmod(0o777)
    _parse_in_fresh_process(tmp, home)
    assert not mark.exists()


def test_a_symlinked_cache_folder_or_file_is_never_followed(tmp_path):
    tmp, home, mark, elsewhere = tmp_path / "tmp", tmp_path / "home", tmp_path / "ran", tmp_path / "other"
    tmp.mkdir()
    elsewhere.mkdir(mode=0o700)
    path = _cache_path(home)
    _plant(elsewhere / path.name, mark)
    path.symlink_to(elsewhere / path.name)
    _parse_in_fresh_process(tmp, home)
    assert not mark.exists()
    path.unlink()
    path.parent.rmdir()
    path.parent.symlink_to(elsewhere)
    _parse_in_fresh_process(tmp, home)
    assert not mark.exists()


def test_the_planted_pickle_would_run_if_loaded(tmp_path):
    """The tests above are only worth something if the planted file really runs when unpickled."""
    mark = tmp_path / "ran"
    _plant(tmp_path / "f", mark)
    with open(tmp_path / "f", "rb") as f:
        f.readline()
        pickle.load(f)
    assert mark.is_dir()
