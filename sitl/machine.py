"""Facts about the installation and the machine a run is on: the package version, the CPU.

A base module (it imports nothing of ours), so that the log's metadata, the MAVLink identity
messages and the bench can all state them without importing each other or the `sitl` root.
"""

from __future__ import annotations

import platform
from importlib.metadata import PackageNotFoundError, version


def package_version() -> str:
    """dodeca-sitl's installed version ("0.0.0+source" from a source tree not installed)."""
    try:
        return version("dodeca-sitl")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "0.0.0+source"


def cpu_name() -> str:
    """The CPU's model name (Linux /proc/cpuinfo), else what `platform` knows of it."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


__all__ = ["cpu_name", "package_version"]
