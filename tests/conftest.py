"""Tests see numpy as the command line does: fsmlang pins numpy to its baseline loops before numpy
is first imported (fsmlang/__init__.py), so import it before any plugin imports numpy (none of
the imports above it loads numpy)."""

import importlib.util
from pathlib import Path

import pytest

import fsmlang  # noqa: F401

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def bench_script():
    """Loads a script of benchmarks/ as a module: ``bench_script("check_bench")``."""
    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load
