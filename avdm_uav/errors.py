"""Project exceptions.

Programming errors (a frame of the wrong shape, an unknown detector name) raise these;
bad *data* (NaN pixels, a black frame) never raises: it gives an invalid ``Estimate``.
"""

from __future__ import annotations


class AVDMError(Exception):
    """Base class of every error this project raises on purpose."""


class ConfigError(AVDMError, ValueError):
    """A configuration value or file is wrong; the message names the key."""


class FrameError(AVDMError, ValueError):
    """A frame cannot be used at all (wrong shape, dimensionality or dtype)."""
