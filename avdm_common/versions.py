"""What ``--version`` says: this package's version, then the versions of the libraries a user
debugging a flight needs to know (the MAVLink libraries, the vehicle's, the compiler's).

Read from the installed distributions' metadata (``importlib.metadata``): nothing is imported,
so ``--version`` answers in milliseconds and says "not installed" for an optional library
(MAVSDK, JSBSim) instead of failing.
"""

from __future__ import annotations

import argparse
import platform
import sys
from collections.abc import Sequence
from importlib import metadata
from typing import Any

__all__ = ["DISTRIBUTION", "LIBRARIES", "VersionAction", "library_versions", "package_version", "version_text"]

DISTRIBUTION = "avdm-uav"  # both commands, avdm-uav and avdm-sim, are this distribution's
LIBRARIES = ("pymavlink", "mavsdk", "jsbsim", "numba", "numpy", "pyserial")  # in the order printed


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def package_version() -> str:
    """This project's version, or "unknown (not installed)" when run from a bare source tree."""
    return _version(DISTRIBUTION) or "unknown (not installed)"


def library_versions(names: Sequence[str] | None = None) -> dict[str, str | None]:
    """Each library's installed version (default: ``LIBRARIES``), None if it is not installed."""
    return {name: _version(name) for name in (LIBRARIES if names is None else names)}


def version_text(prog: str) -> str:
    """Two lines: ``PROG VERSION``, then Python's and each library's version."""
    libs = ", ".join(f"{name} {v if v is not None else 'not installed'}" for name, v in library_versions().items())
    return f"{prog} {package_version()}\nPython {platform.python_version()}, {libs}"


class VersionAction(argparse.Action):
    """``--version``: prints ``version_text`` to stdout and exits 0. (argparse's own version
    action reflows its text into one paragraph, and would read the metadata on every run.)"""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS, **kwargs: Any) -> None:
        kwargs.setdefault("help", "print the version and those of pymavlink, MAVSDK, JSBSim, numba, and exit")
        super().__init__(option_strings, dest=dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:  # fmt: skip
        sys.stdout.write(version_text(parser.prog) + "\n")
        sys.stdout.flush()
        parser.exit(0)
