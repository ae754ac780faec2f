"""Project exceptions.

Programming errors (a frame of the wrong shape, an unknown detector name) raise these;
bad *data* (NaN pixels, a black frame) never raises: it gives an invalid ``Estimate``.
"""

from __future__ import annotations

import numpy as np


class AVDMError(Exception):
    """Base class of every error this project raises on purpose."""


class ConfigError(AVDMError, ValueError):
    """A configuration value or file is wrong; the message names the key."""


class FrameError(AVDMError, ValueError):
    """A frame cannot be used at all (wrong shape, dimensionality or dtype)."""


def check_mono8(frame: object, what: str) -> None:
    """Raises ``FrameError`` unless ``frame`` is a 2-D uint8 array; ``what`` names it in the
    message (``"a recorded frame"``)."""
    if not isinstance(frame, np.ndarray) or frame.ndim != 2 or frame.dtype != np.uint8:
        got = f"{frame.dtype} array of shape {frame.shape}" if isinstance(frame, np.ndarray) else type(frame).__name__
        raise FrameError(f"{what} is a 2-D uint8 array (rows, cols), got a {got}")
