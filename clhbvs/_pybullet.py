"""``pb``: pybullet, imported when first used and without its "pybullet build time: …" banner
on stderr.

``pb`` stands for the module: its first attribute access imports pybullet and copies the
module's names onto it, so later accesses are plain attribute lookups (no cost per call), and
a command that never simulates (``clhbvs --help``, ``validate``) never loads pybullet. The
banner is printed by the C extension when it loads, so stderr's file descriptor is pointed at
/dev/null for the import only (restored at once; where that is not possible, a plain import).
"""

from __future__ import annotations

import os
import sys
from types import ModuleType
from typing import Any


def _import_quietly() -> ModuleType:
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):
        import pybullet

        return pybullet
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 2)
        os.close(null)
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return pybullet


class _Pybullet:
    """pybullet, loaded on first use."""

    def __getattr__(self, name: str) -> Any:  # only for names not copied yet
        if name.startswith("__"):
            raise AttributeError(name)
        self.__dict__.update(vars(_import_quietly()))
        return self.__dict__[name]


pb: Any = _Pybullet()
