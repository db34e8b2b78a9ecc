"""Tests see numpy as the command line does: fsmlang pins numpy to its baseline loops before numpy
is first imported (fsmlang/__init__.py), so import it before any plugin imports numpy."""

import fsmlang  # noqa: F401
