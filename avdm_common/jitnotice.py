"""A word on stderr while numba compiles the kernels, so a first run does not look stuck.

The compiled kernels (``avdm_uav/model/kernels.py``, ``pooling.py``, ``certainty.py``,
``sim_bridge/render_kernels.py``) are compiled at their first call and cached next to the
code (``cache=True``): a fresh install, or kernels whose code changed, compile for some 15 s
while a progress bar sits at 0 %. numba announces each compilation, and only a compilation
(a load from its cache is not one), with its ``numba:compile`` event; ``compile_notice``
listens for it and says ``NOTICE`` once, when the first compilation starts. A run whose
kernels are all cached says nothing. The kernels themselves are untouched.

Only the process that compiles can say it: flights in worker processes (``compare``, a
``textures`` sweep with ``--jobs``) compile silently in the workers.
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Callable, Iterator

__all__ = ["NOTICE", "compile_notice"]

NOTICE = "compiling kernels (first run only)"


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


@contextlib.contextmanager
def compile_notice(say: Callable[[str], None] = _stderr) -> Iterator[None]:
    """Within the block, ``say(NOTICE)`` once when numba first compiles (not when it loads
    from its cache). Imports numba (the commands that use this compile with it anyway)."""
    from numba.core import event

    lock = threading.Lock()
    said = False

    class _Listener(event.Listener):
        def on_start(self, _event: event.Event) -> None:
            nonlocal said
            with lock:
                if said:
                    return
                said = True
            say(NOTICE)

        def on_end(self, _event: event.Event) -> None:
            pass

    with event.install_listener("numba:compile", _Listener()):
        yield
