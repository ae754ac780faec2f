"""CPU time of this process and of another (the recorder), for the flight's cost per frame.

Linux reports a process's user and system time in ``/proc/PID/stat`` (fields 14 and 15, in
clock ticks); elsewhere another process's time is unknown (NaN). This process's own time is
``time.process_time()`` (every thread: MAVSDK's and ZeroMQ's included); a reaped child's is
in ``resource.getrusage(RUSAGE_CHILDREN)``.
"""

from __future__ import annotations

import math
import os
import resource
import time

_TICK_S = 1.0 / os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else math.nan


def own_cpu_s() -> float:
    return time.process_time()


def process_cpu_s(pid: int) -> float:
    """User + system seconds of process ``pid`` so far; NaN if it cannot be read."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read()
    except OSError:
        return math.nan
    fields = stat[stat.rindex(b")") + 2 :].split()  # after "pid (comm) ": field 3 onwards
    return (int(fields[11]) + int(fields[12])) * _TICK_S  # utime, stime (fields 14, 15)


def reaped_children_cpu_s() -> float:
    """User + system seconds of every child process that has ended and been waited for."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime
