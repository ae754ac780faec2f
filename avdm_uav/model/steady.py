"""The multiscale decoder's steady frame in one compiled call (``MultiscaleAVDM.step``'s fast path).

A frame that follows its predecessor (``Timing.NEXT``) while every scale is past its warm-up
and clear of a bridged gap asks each scale for the same few things: pool the frame into the
scale's image, run the layers (``kernels.avdm_image``), decode the window aggregate
(``decoder.Decoder.decode``), gate it and grade it (``certainty.assess``), and, without
fitted tables, decode by q alone (``multiscale._QDecoder``). :func:`steady_frame` does all of
that for every scale in one call and returns one row of numbers per scale; ``AVDM.advance``
does the same in Python around one kernel call per scale, and stays the path for every other
frame (the first ones, gaps, restarts).

The decode here is ``Decoder.decode`` and ``_QDecoder.by_q`` written out: the same checks in
the same order and the same float operations in the same order, compiled without fastmath
(no contraction): the same bits as the Python code, which ``tests/unit/test_multiscale_steady.py``
checks against it. The per-scale state (slot, head, ring position, the estimate a window ago)
is the AVDM instances' own: the caller reads it into ``ints`` and ``floats`` and writes it back.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from avdm_uav.model import certainty
from avdm_uav.model import kernels as K
from avdm_uav.model.avdm import AVDM
from avdm_uav.model.decoder import BlendedTable, CalibratedDecoder, normalised_response_scale
from avdm_uav.model.estimate import Invalid
from avdm_uav.model.frames import Timing
from avdm_uav.model.pooling import pool_level

# Decoder kinds (``floats[s, F_KIND]``).
KIND_PAPER = 0.0  # eq 9 (decoder.PaperDecoder)
KIND_CALIBRATED = 1.0  # the fitted table (decoder.CalibratedDecoder)

# ``ints[s, :]``: the pooling factor and the AVDM instance's state for this frame.
I_FACTOR, I_SLOT, I_HEAD, I_DELAY, I_RING_POS, I_N_RING = range(6)
N_INTS = 6
# ``floats[s, :]``: the scale's decoder and gate parameters, and the estimate a window ago.
F_KIND, F_BY_Q, F_ROWS, F_PITCH, F_ALPHA, F_MIN_CONTRAST, F_A, F_B, F_Q_SCALE, F_DEADBAND, F_MIN_SEP = range(11)
F_FLOOR, F_NOISE_KAPPA, F_BEFORE = 11, 12, 13
N_FLOATS = 14
# ``results[s, :]``: what the scale gave.
R_CODE, R_OMEGA, R_CONF, R_CONTRAST, R_PERIOD, R_RESPONSE, R_RING_OMEGA = range(7)
N_RESULTS = 7

# ``results[s, R_CODE]``: 0 valid, else the reason (CODE_REASONS), or the kernel's status.
CODE_VALID = 0
CODE_REASONS: tuple[Invalid | None, ...] = (
    None,
    Invalid.BLACK_FRAME,
    Invalid.LOW_CONTRAST,
    Invalid.NO_BOUNDARIES,
    Invalid.NON_POSITIVE_RESPONSE,
    Invalid.OUT_OF_RANGE,
    Invalid.NO_MOTION,
)
_BLACK, _LOW_CONTRAST, _NO_BOUNDARIES, _NON_POSITIVE, _OUT_OF_RANGE, _NO_MOTION = 1, 2, 3, 4, 5, 6
CODE_NONFINITE = 100  # the kernel found non-finite pixels: the scale restarts, nothing decoded
CODE_OUT_OF_RANGE = 101  # the kernel found float intensities outside [0, 1] (the caller raises); later scales not run
CODE_NOT_RUN = 102


@nb.njit(cache=True, nogil=True)
def decode(o, p, log_periods, log_w, tab):  # pragma: no cover - compiled
    """``Decoder.decode`` of the window aggregate ``o`` with the parameters ``p`` (``F_*``):
    ``(code, omega_deg_s, contrast, period_deg, response)``."""
    lo = o[K.S_IMIN]
    hi = o[K.S_IMAX]
    total = hi + lo
    contrast = (hi - lo) / total if total > 0.0 else math.nan  # decoder.michelson
    b = o[K.S_BOUNDARIES]
    period = 2.0 * (p[F_ROWS] - 1.0) * p[F_PITCH] / b if b > 0.0 else math.nan  # decoder.period_from_boundaries
    pref = o[K.S_CORR_PREF]
    null = o[K.S_CORR_NULL]
    alpha = p[F_ALPHA]
    calibrated = p[F_KIND] == KIND_CALIBRATED
    if calibrated:  # Python's max / min: the first argument unless the second is larger / smaller
        strong = null if null > pref else pref
        weak = null if null < pref else pref
        response = strong - alpha * weak
    else:
        response = pref - alpha * null
    if contrast != contrast:  # decoder.contrast_gate
        return _BLACK, math.nan, contrast, period, response
    if contrast < p[F_MIN_CONTRAST] or contrast <= 0.0:
        return _LOW_CONTRAST, math.nan, contrast, period, response
    if period != period:
        return _NO_BOUNDARIES, math.nan, contrast, period, response
    if not response > 0.0:
        return _NON_POSITIVE, math.nan, contrast, period, response
    if not calibrated:  # decoder.paper_omega
        omega = p[F_A] * period ** p[F_B] * (1.0 + contrast) / (2.0 * contrast) * math.sqrt(response)
        return CODE_VALID, omega, contrast, period, response
    grad = o[K.S_GRAD]
    grad_sq = o[K.S_GRAD_SQ]
    if not (grad > 0.0 and grad_sq > 0.0):
        return _NO_BOUNDARIES, math.nan, contrast, period, response
    q = p[F_Q_SCALE] * math.sqrt(response / grad)
    omega = K.calibrated_omega(math.log(period), math.log(q), grad / grad_sq, log_periods, log_w, tab, p[F_MIN_SEP])
    direction_index = (pref - null) / (pref + null)
    return CODE_VALID, (-omega if direction_index < -p[F_DEADBAND] else omega), contrast, period, response


@nb.njit(cache=True, nogil=True)
def _scale(frame, scale, bufs, k, slot, head, delay, ring_pos, n_ring, p, res):  # pragma: no cover - compiled
    """One scale of :func:`steady_frame`: its row of ``res`` (``R_*``)."""
    images, hist, coef, scratch, binary, ring, out, pool_rows, log_periods, log_w, tab = bufs
    img = images[slot]
    pool_level(frame, k, scale, pool_rows, img)
    status = K.avdm_image(
        img, True, False, images, slot, hist, head, coef, delay, True, scratch, binary, ring, ring_pos, n_ring, out, 0
    )
    if status != K.STATUS_OK:  # nothing decoded
        res[:] = math.nan
        res[R_CODE] = CODE_NONFINITE if status == K.STATUS_NONFINITE else CODE_OUT_OF_RANGE
        res[R_CONF] = 0.0
        return
    code, omega, contrast, period, response = decode(out, p, log_periods, log_w, tab)
    conf = 0.0
    ring_omega = math.nan
    if code == CODE_VALID:  # AVDM.advance's gate (past warm-up, Timing.NEXT)
        conf = certainty.assess(out, p[F_ALPHA], p[F_DEADBAND], p[F_FLOOR], p[F_NOISE_KAPPA], omega, p[F_BEFORE])
        if conf == certainty.NOISE_ONLY:
            code = _NO_MOTION
            conf = 0.0
        else:
            ring_omega = omega
    if code != CODE_VALID:
        omega = math.nan
    elif p[F_BY_Q] != 0.0:  # _QDecoder.by_q
        pref = out[K.S_CORR_PREF]
        null = out[K.S_CORR_NULL]
        strong = null if null > pref else pref
        weak = null if null < pref else pref
        r = strong - p[F_ALPHA] * weak
        grad = out[K.S_GRAD]
        if r > 0.0 and grad > 0.0 and out[K.S_GRAD_SQ] > 0.0:
            q = p[F_Q_SCALE] * math.sqrt(r / grad)
        else:
            q = math.nan
        if not math.isfinite(q):
            code = _NON_POSITIVE
            omega = math.nan
            response = math.nan
            conf = 0.0
        else:
            omega = -q if (pref - null) / (pref + null) < -p[F_DEADBAND] else q
    res[R_CODE] = code
    res[R_OMEGA] = omega
    res[R_CONF] = conf
    res[R_CONTRAST] = contrast
    res[R_PERIOD] = period
    res[R_RESPONSE] = response
    res[R_RING_OMEGA] = ring_omega


@nb.njit(cache=True, nogil=True)
def steady_frame(frame, scale, bufs, ints, floats, results):  # pragma: no cover - compiled
    """Every scale of one steady frame, finest first: ``results[s]`` (``R_*``) from the
    frame's stored values times ``scale``, the scales' buffers ``bufs[s]`` (the AVDM
    instance's arrays, its pyramid rows, its table) and ``ints[s]``, ``floats[s]``. A scale
    whose kernel reports out-of-range intensities stops the frame there (``CODE_NOT_RUN``
    after it), as the exception does in ``AVDM.advance``."""
    n = ints.shape[0]
    for s in range(n):
        results[s, R_CODE] = CODE_NOT_RUN
    for s in range(n):
        i = ints[s]
        _scale(
            frame,
            scale,
            bufs[s],
            i[I_FACTOR],
            i[I_SLOT],
            i[I_HEAD],
            i[I_DELAY],
            i[I_RING_POS],
            i[I_N_RING],
            floats[s],
            results[s],
        )
        if results[s, R_CODE] == CODE_OUT_OF_RANGE:
            return


def empty_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Placeholders for a scale without a fitted table (its buffers keep one type)."""
    return np.zeros(1), np.zeros(1), np.zeros((2, 1, 3))


class SteadyScales:
    """The Python side of :func:`steady_frame` for the AVDM instances of a multiscale
    decoder: their buffers gathered once, their state read before the call and written back
    after it exactly as ``AVDM.advance`` writes it for such a frame."""

    def __init__(self, models: list[AVDM], pool_rows: list[np.ndarray], factors: tuple[int, ...], by_q: bool) -> None:
        self.models = models
        n = len(models)
        self._ints = np.zeros((n, N_INTS), np.int64)
        self._floats = np.zeros((n, N_FLOATS))
        self._results = np.zeros((n, N_RESULTS))
        bufs = []
        for s, (m, rows, k) in enumerate(zip(models, pool_rows, factors, strict=True)):
            d = m.decoder
            t = d.table if isinstance(d, CalibratedDecoder) else None
            tables = empty_tables() if t is None else (t.log_periods, t.log_w, t.tab)
            bufs.append((m._images, m._hist, m._coef, m._scratch, m._binary, m._ring, m._out, rows, *tables))
            self._ints[s, I_FACTOR] = k
            self._ints[s, I_DELAY] = m._delay
            p = self._floats[s]
            p[F_KIND] = KIND_PAPER if t is None else KIND_CALIBRATED
            p[F_BY_Q] = 1.0 if by_q else 0.0
            p[F_ROWS] = d.rows
            p[F_PITCH] = d.config.pixel_pitch_deg
            p[F_ALPHA] = d.alpha
            p[F_MIN_CONTRAST] = d.min_contrast
            p[F_A] = d.config.decoder.a
            p[F_B] = d.config.decoder.b
            p[F_Q_SCALE] = normalised_response_scale(m.config)
            p[F_MIN_SEP] = BlendedTable.MIN_SEPARATION
        self._bufs = tuple(bufs)

    def ready(self, timing: Timing) -> bool:
        """Whether a frame of this timing is steady at every scale."""
        return timing is Timing.NEXT and all(m._since >= m._warm_up and m._tainted == 0 for m in self.models)

    def run(self, frame: np.ndarray, scale: float) -> list[list[float]]:
        """Advance every scale by one steady frame: each scale's row of ``R_*`` values."""
        ints, floats = self._ints, self._floats
        for s, m in enumerate(self.models):
            window = m._window
            rows = m._rows
            i = ints[s]
            i[I_SLOT] = m._slot
            i[I_HEAD] = m._head
            i[I_RING_POS] = rows % window
            i[I_N_RING] = min(rows + 1, window)
            p = floats[s]
            p[F_DEADBAND] = m._deadband
            p[F_FLOOR] = m._floor
            p[F_NOISE_KAPPA] = m.noise_kappa
            p[F_BEFORE] = m._omegas[(m._since + 1) % window]
        steady_frame(frame, scale, self._bufs, ints, floats, self._results)
        out = self._results.tolist()
        for m, r in zip(self.models, out, strict=True):
            code = r[R_CODE]
            if code == CODE_NONFINITE:
                m._restart()  # as AVDM.advance: the stream is broken here
                continue
            if code == CODE_OUT_OF_RANGE:
                lo, hi = m._out[K.S_IMIN], m._out[K.S_IMAX]
                raise ValueError(
                    f"float frames must hold intensities in [0, 1]; this one spans [{lo:.4g}, {hi:.4g}] "
                    "(pass uint8, or scale the frame)"
                )
            m._slot ^= 1
            m._head = (m._head + 1) % m._lags
            m._since = since = m._since + 1
            m._rows += 1
            m._omegas[since % m._window] = r[R_RING_OMEGA]
        return out
