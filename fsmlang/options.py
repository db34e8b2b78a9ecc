"""Command-line values checked where they enter: argparse types with their ranges.

A value out of range is refused by argparse before any work starts (exit 2, with the option's
name and what it accepts). Output paths are checked the same way, so a long run never ends in
an output that cannot be written.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path


def whole(low: int = 0, high: int = 2**63 - 1, what: str = ""):
    """A whole number in [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"`{text}` is not a whole number") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{value} is out of range: {_range(low, high)}{what}")
        return value

    return parse


def number(low: float = -math.inf, high: float = math.inf, *, above: bool = False, what: str = ""):
    """A finite number in [low, high] (or (low, high] with ``above``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"`{text}` is not a number") from None
        low_ok = value > low if above else value >= low
        if not (math.isfinite(value) and low_ok and value <= high):
            bound = (f"more than {low:g}" if above else f"at least {low:g}") if math.isfinite(low) else ""
            top = f"at most {high:g}" if math.isfinite(high) else ""
            raise argparse.ArgumentTypeError(f"{text} is out of range: a finite number "
                                             + " and ".join(b for b in (bound, top) if b) + what)
        return value

    return parse


def _range(low: int, high: int) -> str:
    return f"at least {low}" if high >= 2**63 - 1 else f"from {low} to {high}"


def _checked(check):
    """A path check that turns what the operating system says of a bad name (too long, a NUL
    byte) into the option's error."""

    def parse(text: str) -> str:
        try:
            return check(text)
        except (OSError, ValueError) as err:
            raise argparse.ArgumentTypeError(f"{text[:80]}: {getattr(err, 'strerror', None) or err}") from None

    parse.__name__ = check.__name__
    return parse


@_checked
def output_file(text: str) -> str:
    """A file that can be written: its folder exists and is writable, and it is not a folder."""
    path = Path(text)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder; give a file name")
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise argparse.ArgumentTypeError(f"{text}: not writable")
    return text


@_checked
def output_folder(text: str) -> str:
    """A folder that exists and is writable, or can be made (its nearest existing parent is a
    writable folder)."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a file; give a folder")
    existing = next(p for p in (path, *path.parents) if p.exists() or str(p) in ("", "."))
    existing = existing if str(existing) else Path(".")
    if not existing.is_dir() or not os.access(existing, os.W_OK):
        raise argparse.ArgumentTypeError(f"{text}: cannot be created under {existing}")
    return text


SEED = whole(0, 2**63 - 1)
COUNT = whole(1)
FRACTION = number(0.0, 1.0, what=" (a fraction)")
PROBABILITY = number(0.0, 1.0, what=" (a probability)")
