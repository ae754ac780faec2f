"""How sure the AVDM is of an estimate: ``Estimate.confidence`` from the model's own statistics.

Pure functions of the window aggregate (``kernels.S_*`` columns, see ``AVDM.window_aggregate``)
and of the estimate a window earlier; no state, no I/O. Everything is a ratio of quantities
the layers measure, so it holds for any contrast and brightness.

**Motion evidence** ``E`` (the noise gate, and the first factor). Temporally independent
sensor noise makes the lamina output ``P`` of neighbouring pixels independent, and the
rectified product of two independent zero-mean values is *not* zero-mean: a static scene
with 1 % noise gives both correlator arms a positive response of equal size, which the
calibrated decoder read as 15-40 deg/s forward (inside its direction dead band). Moving
texture makes the temporal change of neighbours correlate (same sign for textures coarser
than a few pixels, opposite for pixel-scale ones), or makes one arm stronger than the other
(fine gratings, fast motion). So, over the window,

- coherence ``kappa = (S - X) / (S + X)``: ``S`` the same-sign (ON x ON + OFF x OFF, the
  paper's eq 6 products) and ``X`` the cross-sign (ON x OFF) products of both arms. Noise: 0.
  A smooth texture moving: close to 1 (noise of equal power halves it). A pixel-scale texture
  moving: close to -1.
- direction index ``DI = (pref - null) / (pref + null)``. Noise: 0.

``E = max(|kappa|, |DI|)``. For noise alone both are zero within their sampling spread (kappa
measured from the coherence of noise alone where the input's pixels share their noise, as the
multiscale decoder's blurred scales do: ``relative_coherence``),
measured at ``1.4 / sqrt(N)`` (``N`` = detector pairs x window frames) for eyes of 8 x 8 to
66 x 60; the estimate is invalid (``no-motion-above-noise``) unless ``E`` clears
``floor = NOISE_GATE / sqrt(N)`` (0.041 for the 66 x 60 eye, 0.060 for 30 x 60: well above
any static-noise window seen, below the slowest real motion measured, e.g. 0.16 for an
8-degree grating at 25 deg/s). ``f_motion = (E - floor) / (1 - floor)``, clipped to [0, 1]:
for smooth textures, about the fraction of the response that is motion rather than noise.

**The other factors**, each 1 when everything agrees and 0.5 at a stated balance point:

- ``f_texture = G / (G + G_floor)``: the texture's rectified gradient energy against that of
  white noise at ``TEXTURE_NOISE_FLOOR`` (2 grey levels of 255): 0.5 when the texture is no
  stronger than such noise.
- ``f_pathways = sqrt(min / max)`` of the ON and the OFF pathway's products: moving texture
  drives both alike (each pixel brightens and darkens as edges pass); a change of lighting
  drives one. 0.5 when one is 4 times the other.
- ``f_halves = 1 / (1 + (ln(q_top / q_bottom) / ln 1.5)^2)``: the normalised response
  ``q ~ sqrt(R / G)`` of the top and bottom halves of the rows (0 when their directions
  disagree). 0.5 when the halves differ by a factor 1.5.
- ``f_time = 1 / (1 + (ln(omega / omega_before) / ln 2)^2)``: against the estimate one window
  earlier (independent frames; 1 when there is none). 0.5 when the speed doubled or halved
  within a window (50 ms); 0 when the sign flipped.

``confidence = f_motion f_texture f_pathways f_halves f_time``, in [0, 1]. Invalid estimates
have 0. Suggested use: >= 0.7 trust; 0.3-0.7 use with the measurement noise scaled by
1 / confidence; < 0.3 no measurement. It does not see temporal aliasing (a texture too fast
for the correlator reads slow, consistently).

The peers' confidence (``peer_confidence``, end of the module) applies the same ideas to
what a peer measures. ``assess`` is compiled (numba, strict IEEE): it runs for every frame
of every model.
"""

from __future__ import annotations

import itertools
import math

import numba as nb
import numpy as np

from avdm_uav.model import kernels as K

NOISE_GATE = 8.0  # the gate on E, in units of 1 / sqrt(N): ~5.7 sampling sigmas of noise alone
TEXTURE_NOISE_FLOOR = 2.0 / 255.0  # noise std (fraction of full scale) that texture must exceed
_LN_HALVES = math.log(1.5)
_LN_TIME = math.log(2.0)


def _white_noise_gradient_energy(sigma: float) -> float:
    """S_GRAD of white Gaussian noise of std ``sigma`` (the seven-point stencil's neighbour
    products, rectified, halved for the ON and OFF detectors, as ``kernels`` computes it)."""
    stencil = (1.0, -9.0, 45.0, 0.0, -45.0, 9.0, -1.0)
    var = sum(c * c for c in stencil) / 3600.0 * sigma**2
    rho = sum(a * b for a, b in itertools.pairwise(stencil)) / sum(c * c for c in stencil)
    mean_abs = 2.0 * var / math.pi * (math.sqrt(1.0 - rho * rho) + rho * math.asin(rho))
    return 0.25 * (mean_abs + rho * var)  # E[(ab)+] / 2


G_FLOOR = _white_noise_gradient_energy(TEXTURE_NOISE_FLOOR)


def evidence_floor(rows: int, cols: int, window_frames: int) -> float:
    """The gate on the motion evidence for an eye of ``rows x cols`` and a window of frames."""
    return min(1.0, NOISE_GATE / math.sqrt(max(1, (rows - 1) * cols * window_frames)))


NOISE_ONLY = -1.0  # what ``assess`` returns when the motion evidence is below the gate


def coherence(o: np.ndarray) -> float:
    """``kappa = (S - X) / (S + X)`` of a window aggregate (NaN when both arms are empty)."""
    same = o[K.S_CORR_PREF] + o[K.S_CORR_NULL]
    cross = o[K.S_CROSS]
    return float((same - cross) / (same + cross)) if same + cross > 0.0 else math.nan


@nb.njit(cache=True, nogil=True)
def relative_coherence(kappa, noise_kappa):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """The coherence ``kappa`` measured from that of noise alone, ``noise_kappa``:
    ``(kappa - k0) / (1 - k0 kappa)``, which maps ``k0`` to 0 and keeps -1 and 1 (a smooth
    texture moving, a pixel-scale one) where they are. ``k0`` is 0 for a camera's own
    pixels (their noise is independent); pixels that share noise, such as the multiscale
    decoder's blurred scales (``multiscale.noise_coherence``: -0.43 for its [1, 2, 1] blur),
    make static noise look coherent, which the gate must not count as motion. Compiled: the
    gate (``assess``) calls it for every frame; callable from Python as it is."""
    if noise_kappa == 0.0:
        return kappa
    return (kappa - noise_kappa) / (1.0 - noise_kappa * kappa)


def motion_evidence(o: np.ndarray, noise_kappa: float = 0.0) -> float:
    """``E = max(|kappa|, |DI|)`` of a window aggregate (0 when the arms are empty), kappa
    taken from that of noise alone (:func:`relative_coherence`)."""
    same = o[K.S_CORR_PREF] + o[K.S_CORR_NULL]
    if not same > 0.0:
        return 0.0
    kappa = relative_coherence(coherence(o), noise_kappa)
    di = (o[K.S_CORR_PREF] - o[K.S_CORR_NULL]) / same
    return float(max(abs(kappa), abs(di)))


@nb.njit(cache=True, nogil=True)
def assess(o, alpha, deadband, floor, noise_kappa, omega_deg_s, omega_before_deg_s):  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    """``Estimate.confidence`` of a decoded estimate (see the module docstring), in [0, 1], or
    ``NOISE_ONLY`` when its motion evidence is below ``floor`` (:func:`evidence_floor`).

    ``o``: the window aggregate (float64, ``kernels.S_*`` columns); ``noise_kappa``: the
    coherence of noise alone for this model's input (:func:`relative_coherence`; 0 for a
    camera's own pixels); ``omega_before_deg_s``:
    the estimate one window earlier (NaN: none). Compiled (strict IEEE, no fastmath: the same
    bits in every build) because it runs for every frame of every model; ``assess.py_func``
    is the same code in Python."""
    pref = o[K.S_CORR_PREF]
    null = o[K.S_CORR_NULL]
    same = pref + null
    if not same > 0.0:
        return NOISE_ONLY
    cross = o[K.S_CROSS]
    kappa = relative_coherence((same - cross) / (same + cross), noise_kappa)
    di = (pref - null) / same
    evidence = max(abs(kappa), abs(di))
    if evidence < floor:
        return NOISE_ONLY
    grad = o[K.S_GRAD]
    if not grad > 0.0:
        return 0.0
    c = min(1.0, (evidence - floor) / (1.0 - floor)) * grad / (grad + G_FLOOR)
    # ON and OFF pathways: the ON x ON and the OFF x OFF products of both arms
    on = o[K.S_ON]
    off = same - on
    if not (on > 0.0 and off > 0.0):
        return 0.0
    c *= math.sqrt(off / on if on > off else on / off)
    # top and bottom halves: R / G of each, signed by its direction
    g_top = o[K.S_TOP_GRAD]
    g_bottom = o[K.S_BOT_GRAD]
    if g_top > 0.0:  # else the top half has no pairs (tiny eyes): no verdict
        p = o[K.S_TOP_PREF]
        n = o[K.S_TOP_NULL]
        r_top = (p - alpha * n if p >= n else n - alpha * p) / g_top
        top_back = p + n > 0.0 and (p - n) < -deadband * (p + n)
        p = o[K.S_BOT_PREF]
        n = o[K.S_BOT_NULL]
        r_bottom = (p - alpha * n if p >= n else n - alpha * p) / g_bottom if g_bottom > 0.0 else 0.0
        bottom_back = p + n > 0.0 and (p - n) < -deadband * (p + n)
        if not (r_top > 0.0 and r_bottom > 0.0) or top_back != bottom_back:
            return 0.0
        x = 0.5 * math.log(r_top / r_bottom) / _LN_HALVES  # q is sqrt(R / G)
        c /= 1.0 + x * x
    # over time: against the estimate one window earlier
    if omega_before_deg_s == omega_before_deg_s and omega_before_deg_s != 0.0 and omega_deg_s != 0.0:  # not NaN
        ratio = omega_deg_s / omega_before_deg_s
        if not ratio > 0.0:
            return 0.0
        x = math.log(ratio) / _LN_TIME
        c /= 1.0 + x * x
    return c


# --- The peers' confidence (``detectors/base.py``): the same ideas on what a peer measures ------
# A peer gives a speed for the whole field and, where it can, for the top and bottom halves of
# the rows. Differences are taken relative to the larger speed plus a small absolute tolerance,
# so that a speed near zero (a hover, which Farneback reads correctly) is not taken as a
# disagreement. ``texture_factor`` uses the frame's own row-to-row differences.

PEER_HALVES_REL = 1.0 / 3.0  # halves a factor 1.5 apart: 0.5
PEER_TIME_REL = 0.5  # the speed doubled or halved within a window: 0.5
PEER_ABS_TOL_DEG_S = 5.0  # speeds closer than this always agree (the static-scene tolerance)


def agreement(a: float, b: float, rel_tol: float, abs_tol: float = PEER_ABS_TOL_DEG_S) -> float:
    """``1 / (1 + x^2)`` with ``x = (a - b) / (rel_tol max(|a|, |b|) + abs_tol)``; 0 where either is NaN."""
    x = (a - b) / (rel_tol * max(abs(a), abs(b)) + abs_tol)
    return 1.0 / (1.0 + x * x) if x == x else 0.0


def texture_factor(row_difference_energy: float) -> float:
    """Mean squared row-to-row difference of a frame against that of white noise at
    ``TEXTURE_NOISE_FLOOR`` (``2 sigma^2``): 0.5 when the texture is no stronger than it."""
    floor = 2.0 * TEXTURE_NOISE_FLOOR**2
    e = row_difference_energy
    return e / (e + floor) if e > 0.0 else 0.0


def peer_confidence(
    row_difference_energy: float, halves_deg_s: tuple[float, float] | None, omega_deg_s: float, omega_before_deg_s: float
) -> float:
    """A peer's confidence: texture x agreement of the halves (if measured) x over time (if there is an earlier estimate)."""
    c = texture_factor(row_difference_energy)
    if halves_deg_s is not None:
        c *= agreement(halves_deg_s[0], halves_deg_s[1], PEER_HALVES_REL)
    if omega_before_deg_s == omega_before_deg_s:
        c *= agreement(omega_deg_s, omega_before_deg_s, PEER_TIME_REL)
    return c


def coherence_factor(coherence: float, floor: float) -> float:
    """``(|c| - floor) / (1 - floor)`` in [0, 1]: a peer's mean response over its detectors'
    mean magnitude (0 for noise alone, within ~1.4 / sqrt(N)) above the noise gate."""
    if not (floor < 1.0 and coherence == coherence):
        return 0.0
    return min(1.0, max(0.0, (abs(coherence) - floor) / (1.0 - floor)))


def two_dimensional_factor(gxx: float, gyy: float, gxy: float) -> float:
    """``2 l_min / (l_min + l_max)`` of the frame's mean structure tensor ``[[gxx, gxy], [gxy, gyy]]``:
    1 for texture with gradients in every direction, 0 for 1-D texture (stripes), which a
    2-D optical flow cannot see move (the aperture problem: Farneback returns zero flow)."""
    half_trace = 0.5 * (gxx + gyy)
    root = math.sqrt(max(0.0, 0.25 * (gxx - gyy) ** 2 + gxy * gxy))
    lo, hi = half_trace - root, half_trace + root
    return max(0.0, 2.0 * lo / (lo + hi)) if hi > 0.0 else 0.0
