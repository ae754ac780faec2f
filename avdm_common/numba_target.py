"""One compile target for every numba kernel, whatever CPU model runs them.

Numba compiles for the host CPU model by default (``znver3``, ``skylake``, ...), and LLVM's
choices for that model (which loops it vectorises, where ``fastmath={"contract"}`` fuses a
multiply and an add) change the last bits of float results. Measured: the renderer's
grating frames, recorded on an Intel AVX2 machine, differed on an AMD EPYC (znver3) one in
12 of 30 fixture cases, and matched bit for bit there once compiled for ``skylake``. So on an
x86-64 CPU with the AVX2 generation's instructions every kernel is compiled for the same
model, ``skylake`` (AVX2 and FMA; no AVX-512), and lockstep flights, replays and fixtures
give the same bits on any such machine. Elsewhere (an older x86-64, ARM) the host's model
stays, and bits may differ from the fixtures. ``NUMBA_CPU_NAME`` set by the user wins.

It must run before numba is imported: each of the project's packages imports this module
first (``avdm_common``, ``avdm_uav`` and ``sim_bridge``'s ``__init__``).
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

TARGET_CPU = "skylake"
# what LLVM's skylake target may emit, as /proc/cpuinfo names them
TARGET_FLAGS = frozenset({"avx", "avx2", "fma", "f16c", "bmi1", "bmi2", "adx", "movbe", "popcnt", "sse4_2", "xsave", "rdrand"})


def host_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> frozenset[str]:
    """The first processor's flags (empty where there is no /proc/cpuinfo)."""
    try:
        for line in cpuinfo.read_text(encoding="ascii", errors="replace").splitlines():
            if line.startswith("flags"):
                return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


def pin(environ: dict[str, str] | os._Environ[str] = os.environ, flags: frozenset[str] | None = None) -> str | None:
    """Set ``NUMBA_CPU_NAME`` to ``TARGET_CPU`` if unset and the host can run that target;
    returns the name in force (None: numba's default, the host's model)."""
    if "NUMBA_CPU_NAME" in environ:
        return environ["NUMBA_CPU_NAME"]
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return None
    have = host_flags() if flags is None else flags
    if not have >= TARGET_FLAGS:
        return None
    environ["NUMBA_CPU_NAME"] = TARGET_CPU
    return TARGET_CPU


pin()
