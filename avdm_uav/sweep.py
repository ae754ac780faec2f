"""Running many independent jobs (flights, sweep points) across cores with Dask.

The only module that imports dask (the ``sweep`` extra). With ``jobs=1``, or without Dask,
jobs run one after another in this process.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")


def map_jobs(fn: Callable[[T], R], items: Sequence[T], jobs: int = 1) -> list[R]:
    """``[fn(x) for x in items]``, in ``jobs`` worker processes when ``jobs > 1``.

    ``fn`` must be a module-level function (it is pickled to the workers).
    """
    if jobs <= 1 or len(items) <= 1:
        return [fn(x) for x in items]
    try:
        import dask
    except ModuleNotFoundError as exc:  # pragma: no cover - the extra is in [dev]
        raise RuntimeError("parallel jobs need Dask: pip install -e '.[sweep]' (or use --jobs 1)") from exc
    tasks = [dask.delayed(fn)(x) for x in items]
    return list(dask.compute(*tasks, scheduler="processes", num_workers=jobs))
