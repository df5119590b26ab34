"""Shared pytest set-up: make ``import vaopp_addon`` work from any working directory.

The repo root goes on sys.path (not tests/): the root's own ``__init__.py`` is the extension
entry point and imports bpy, so it must never be imported as a package by the tests.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
