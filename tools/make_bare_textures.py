"""Write the ground pictures of the bare-ground scenarios (configs/textures/*.png).

Each is a map seen from above (top of the picture forward, along the track): the first
``textured_m`` metres a sine grating across the track (what the companion calibrates on),
then nothing the vision can use:

- ``bare_uniform.png``: a uniform grey (only the camera's noise is left to see);
- ``bare_stripes_along.png``: stripes along the track (plenty of contrast, no motion to see).

    python tools/make_bare_textures.py        # rewrites them; the scenarios give their size in metres
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

OUT = Path(__file__).resolve().parent.parent / "configs" / "textures"
LENGTH_M, WIDTH_M = 200.0, 2.1  # the picture's ground size: x (along the track) by y (7 grating periods)
TEXEL_M = 0.02  # along the track; across: WIDTH_M / COLS
COLS = 84
TEXTURED_M = 30.0  # the grating under the start and the calibration
PERIOD_M, CONTRAST, BRIGHTNESS = 0.3, 0.8, 0.6  # the shipped scenarios' grating


def grating(x_m: np.ndarray) -> np.ndarray:
    return BRIGHTNESS * (1.0 + CONTRAST * np.sin(2 * np.pi * x_m / PERIOD_M)) / (1.0 + CONTRAST)


def picture(bare: np.ndarray) -> np.ndarray:
    """Rows from the bottom (x = 0) up: the grating, then ``bare`` (one row, COLS values)."""
    rows = round(LENGTH_M / TEXEL_M)
    x = (np.arange(rows) + 0.5) * TEXEL_M
    img = np.repeat(grating(x)[:, None], COLS, axis=1)
    img[x >= TEXTURED_M] = bare[None, :]
    return np.round(img[::-1] * 255).astype(np.uint8)  # the picture's top is forward


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    y = (np.arange(COLS) + 0.5) * WIDTH_M / COLS
    cv2.imwrite(str(OUT / "bare_uniform.png"), picture(np.full(COLS, 0.45)))
    cv2.imwrite(str(OUT / "bare_stripes_along.png"), picture(grating(y)))
    print(f"wrote {OUT}/bare_uniform.png and bare_stripes_along.png ({LENGTH_M:g} x {WIDTH_M:g} m)")


if __name__ == "__main__":
    main()
