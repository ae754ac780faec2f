"""The cross-track decode (the 2-D AVDM): the image motion along and across the track.

One AVDM decodes along its rows only, and for 2-D motion it reads the **magnitude** of the
motion, not its component: its correlators' symmetric response is motion energy whatever the
direction (for slow motion over an isotropic texture the temporal change is
``P ~ -(u I_x + v I_y)``, so ``R / G ~ u^2 + v^2``). Only the direction index
``DI = (pref - null) / (pref + null)`` carries the component along the instance's axis. So a
second instance runs on the transposed region of interest (its rows are the image's columns:
its preferred direction is the scene moving toward increasing column index), and:

- **direction** ``phi = atan2(atanh DI_cross, atanh DI_along)``: both instances share the same
  layers and see the same texture, so for an isotropic texture their direction indices are
  the same function of the component along their axes; ``atanh DI = ln(pref / null) / 2``,
  the arms' log ratio, is that function unsaturated (DI itself tends to 1 at speed over sharp
  edges, which bends ``atan2(DI_cross, DI_along)`` toward 45 deg). Measured on held-out
  textures: 2.0 deg median, 11.9 deg p90 (docs/MODEL.md, "The cross-track decode");
- **speed**: each instance's calibrated magnitude ``m`` (the calibrated decoder's table, the
  same for the transposed instance: measured, the table is the eye's, not the region's) is
  right for motion along its own axis and reads low across it at speed, so
  ``speed = (m_along cos^2 phi + m_cross sin^2 phi) / (cos^2 phi + sin^2 phi)`` over the
  instances that decoded (each weighted by how much the motion lies along its axis), times
  the gain of ``CrossTrackConfig.speed_gain`` (1 on either axis by construction; none by
  default: fitted on 1/f noise and dots it did not carry over to held-out textures);
- ``along = speed cos phi`` (toward increasing row), ``cross = speed sin phi`` (toward
  increasing column): raw image motion, the vehicle's rotation included.

Unknown (invalid) when the frame timing or the contrast rules the model out, when neither
instance sees motion above noise (``no-motion-above-noise``: a hover, a frozen camera), and
when either axis's texture is at the sensor noise's (``no-texture-above-noise``): the
sharpness ``kappa = G / <g^2>`` of white noise through the model's seven-point derivative is a
fixed number (``KAPPA_NOISE`` = 0.113, whatever its level; the gate adds ``KAPPA_MARGIN``
for its sampling spread) and every texture's is above it
(the finest the decoder is fitted on, an 8-degree grating, has 0.159); stripes across the
track leave the transposed instance noise alone, and with no gate it reads them as 1500 deg/s
at confidence 0.9. Motion along the track over good texture with no motion above noise across
it is a measurement: ``DI_cross`` within its spread of 0 gives a cross-track flow of ~0.

``Flow2D.confidence`` in [0, 1]: ``f_evidence f_texture f_direction f_time`` (see
``CrossTrackAVDM._confidence``). Pure: no I/O, no clock; the state is the two instances'.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np

from avdm_common.configio import require
from avdm_uav.model import certainty
from avdm_uav.model import kernels as K
from avdm_uav.model.avdm import AVDM
from avdm_uav.model.config import AVDMConfig, DecoderKind
from avdm_uav.model.decoder import CalibratedDecoder, contrast_gate, michelson
from avdm_uav.model.estimate import Estimate, Invalid
from avdm_uav.model.frames import check_frame


def _kappa_noise() -> float:
    """The sharpness ``S_GRAD / S_GRAD_SQ`` of white noise (any level): ``certainty``'s
    gradient energy of white noise over the variance of the seven-point derivative."""
    stencil = (1.0, -9.0, 45.0, 0.0, -45.0, 9.0, -1.0)
    return certainty.G_FLOOR / (sum(c * c for c in stencil) / 3600.0 * certainty.TEXTURE_NOISE_FLOOR**2)


KAPPA_NOISE = _kappa_noise()  # 0.1131
KAPPA_MARGIN = 0.006  # noise alone measured 0.1136-0.1148 over a 60 x 30 window (clipped at black: higher)
DIRECTION_HALF_RAD = 0.1  # f_direction is 0.5 when the direction's sampling spread is this (5.7 deg)
TIME_REL = 0.5  # f_time is 0.5 when the flow changed by half its speed (plus TIME_ABS) within a window
TIME_ABS_DEG_S = 5.0
_DI_MAX = 0.999999  # |DI| is 1 only when one arm is empty
MIN_SPEED_WEIGHT = 0.5  # the instances that decoded must carry at least this much of the direction's weight
_TIMING = (Invalid.WARMING_UP, Invalid.NON_FINITE, Invalid.GAP, Invalid.TIMESTAMP_BACKWARDS,
           Invalid.TIMESTAMP_NON_FINITE, Invalid.RATE_MISMATCH)  # fmt: skip


@dataclass(frozen=True)
class CrossTrackConfig:
    """The cross-track decode's own constants (docs/MODEL.md, "The cross-track decode").

    ``kappa_texture``: the sharpness at which an axis's texture factor reaches 1 (KAPPA_NOISE:
    0); ``speed_gain``: the fitted gain on the weighted speed by the angle from the nearer
    axis, ``(angle_nodes_deg, speed_nodes_deg_s, gain[angle][speed])`` interpolated linearly in
    angle and log speed, or None (gain 1)."""

    kappa_texture: float = 0.159  # the finest fitted texture's sharpness (the 8-degree sine grating)
    log_ratio: bool = True  # direction from atanh(DI) = ln(pref / null) / 2 (False: from DI itself)
    angle_nodes_deg: tuple[float, ...] = ()
    speed_nodes_deg_s: tuple[float, ...] = ()
    speed_gain: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self) -> None:
        lo = KAPPA_NOISE + KAPPA_MARGIN
        require(lo < self.kappa_texture <= 1.0, "kappa_texture", f"must be in ({lo:.4f}, 1]")
        a, s, g = self.angle_nodes_deg, self.speed_nodes_deg_s, self.speed_gain
        if a or s or g:
            require(len(a) >= 2 and a[0] == 0.0 and a[-1] <= 45.0 and all(y > x for x, y in itertools.pairwise(a)),
                    "angle_nodes_deg", "must increase from 0 to at most 45 deg")  # fmt: skip
            require(len(s) >= 2 and s[0] > 0 and all(y > x for x, y in itertools.pairwise(s)),
                    "speed_nodes_deg_s", "must be positive and increasing")  # fmt: skip
            require(len(g) == len(a) and all(len(r) == len(s) and all(0.2 < x < 5.0 for x in r) for r in g),
                    "speed_gain", f"needs {len(a)} rows of {len(s)} gains in (0.2, 5)")  # fmt: skip

    def gain(self, angle_deg: float, speed_deg_s: float) -> float:
        """The speed gain at ``angle_deg`` from the nearer axis (0-45) and a weighted speed."""
        if not self.speed_gain:
            return 1.0
        g = np.asarray(self.speed_gain, np.float64)
        ls = np.log(np.asarray(self.speed_nodes_deg_s))
        x = math.log(min(max(speed_deg_s, self.speed_nodes_deg_s[0]), self.speed_nodes_deg_s[-1]))
        per_angle = [float(np.interp(x, ls, row)) for row in g]
        return float(np.interp(min(max(angle_deg, 0.0), 45.0), self.angle_nodes_deg, per_angle))


@dataclass(frozen=True, slots=True)
class Flow2D:
    """One frame's 2-D image motion, deg/s, raw (the vehicle's rotation in it).

    ``along_deg_s``: toward increasing row index (forward flight at v over h: +v/h);
    ``cross_deg_s``: toward increasing column index (flying right at vy: the ground moves
    toward decreasing column, -vy/h; docs/FLOW-SENSOR.md). NaN and ``reason`` when invalid;
    ``confidence`` in [0, 1], 0 when invalid."""

    along_deg_s: float
    cross_deg_s: float
    valid: bool
    reason: Invalid | None
    confidence: float
    direction_deg: float = math.nan  # atan2(cross, along), deg
    speed_deg_s: float = math.nan
    di_along: float = math.nan  # the direction indices (diagnostics)
    di_cross: float = math.nan
    t_s: float | None = None
    frame_index: int = -1

    @staticmethod
    def invalid(reason: Invalid, t_s: float | None = None, frame_index: int = -1) -> Flow2D:
        return Flow2D(math.nan, math.nan, False, reason, 0.0, t_s=t_s, frame_index=frame_index)


def direction_index(o: np.ndarray) -> float:
    """``(pref - null) / (pref + null)`` of a window aggregate (NaN when both arms are empty)."""
    pref, null = float(o[K.S_CORR_PREF]), float(o[K.S_CORR_NULL])
    return (pref - null) / (pref + null) if pref + null > 0.0 else math.nan


def sharpness(o: np.ndarray) -> float:
    """``kappa = S_GRAD / S_GRAD_SQ`` (NaN when the frame has no gradient)."""
    g, g2 = float(o[K.S_GRAD]), float(o[K.S_GRAD_SQ])
    return g / g2 if g2 > 0.0 else math.nan


class CrossTrackAVDM:
    """The along-track AVDM and a transposed one over the same region of interest.

    ``CrossTrackAVDM(config, shape=(rows, cols))``; ``step(frame, t_s) -> Flow2D``. With
    ``along=`` an AVDM of the same layers that the caller steps itself (the companion's
    detector), ``step(frame, t_s, along_estimate)`` reads that instance's window instead of
    running its own: the along-track model's outputs are untouched, and the decode costs one
    instance more, not two."""

    def __init__(self, config: AVDMConfig, shape: tuple[int, int], along: AVDM | None = None,
                 cross_config: CrossTrackConfig | None = None) -> None:  # fmt: skip
        cal = dataclasses.replace(config, decoder=dataclasses.replace(config.decoder, kind=DecoderKind.CALIBRATED))
        rows, cols = int(shape[0]), int(shape[1])
        if along is not None and (along.shape != (rows, cols) or _layers(along.config) != _layers(config)):
            raise ValueError("CrossTrackAVDM: the shared along-track AVDM must have this shape and these layers")
        self.shape = (rows, cols)
        self.config = cross_config if cross_config is not None else CrossTrackConfig()
        self._own = along is None
        self.along = along if along is not None else AVDM(cal, (rows, cols))
        self.cross = AVDM(cal, (cols, rows))
        self._dec_along = CalibratedDecoder(cal, rows)
        self._along_calibrated = self.along.config.decoder.kind is not DecoderKind.PAPER  # its omega is the table's
        self._floor_along = certainty.evidence_floor(rows, cols, config.window_frames)
        self._floor_cross = certainty.evidence_floor(cols, rows, config.window_frames)
        self._sigma_di = 1.4 / math.sqrt(max(1, (min(rows, cols) - 1) * max(rows, cols) * config.window_frames))
        self._window = config.window_frames
        self.reset()

    def reset(self) -> None:
        """Forget all motion history (a shared along-track instance is the caller's to reset)."""
        if self._own:
            self.along.reset()
        self.cross.reset()
        self._before: list[tuple[float, float] | None] = [None] * self._window
        self._n = 0

    def step(self, frame: np.ndarray, t_s: float | None = None, along_estimate: Estimate | None = None) -> Flow2D:
        """One frame (the region of interest, rows along the track) -> its 2-D flow."""
        if self._own:
            along_estimate = self.along.step(frame, t_s)
        elif along_estimate is None:
            raise ValueError("CrossTrackAVDM.step: a shared along-track AVDM needs its estimate for this frame")
        frame, _, _ = check_frame(frame, self.shape)
        cross_estimate = self.cross.step(np.ascontiguousarray(frame.T), t_s)
        self._n += 1
        slot = self._n % self._window
        before = self._before[slot]
        self._before[slot] = None
        flow = self._decode(along_estimate, cross_estimate, before)
        if flow.valid:
            self._before[slot] = (flow.along_deg_s, flow.cross_deg_s)
        return flow

    def _decode(self, ea: Estimate, ec: Estimate, before: tuple[float, float] | None) -> Flow2D:
        t_s, index = ea.t_s, ea.frame_index
        for e in (ea, ec):
            if not e.valid and e.reason in _TIMING:
                return Flow2D.invalid(e.reason, t_s, index)
        oa, oc = self.along.window_aggregate(), self.cross.window_aggregate()
        gate = contrast_gate(michelson(oa[K.S_IMIN], oa[K.S_IMAX]), self.along.config.min_contrast)
        if gate is not None:
            return Flow2D.invalid(gate, t_s, index)
        ev_a, ev_c = certainty.motion_evidence(oa), certainty.motion_evidence(oc)
        if ev_a < self._floor_along and ev_c < self._floor_cross:
            return Flow2D.invalid(Invalid.NO_MOTION, t_s, index)
        f_tex = min(self._texture_factor(sharpness(oa)), self._texture_factor(sharpness(oc)))
        if not f_tex > 0.0:
            return Flow2D.invalid(Invalid.NO_TEXTURE, t_s, index)
        di_a, di_c = direction_index(oa), direction_index(oc)
        if not (math.isfinite(di_a) and math.isfinite(di_c)) or (di_a == 0.0 and di_c == 0.0):
            return Flow2D.invalid(Invalid.NO_MOTION, t_s, index)
        if self.config.log_ratio:  # atanh(DI): the arms' log ratio, which does not saturate at 1 as DI does
            phi = math.atan2(math.atanh(max(-_DI_MAX, min(_DI_MAX, di_c))), math.atanh(max(-_DI_MAX, min(_DI_MAX, di_a))))
        else:
            phi = math.atan2(di_c, di_a)
        wa, wc = math.cos(phi) ** 2, math.sin(phi) ** 2
        num = den = 0.0
        # each instance's calibrated magnitude: its own estimate's when it decoded with the calibrated decoder
        # (a window with no motion above noise on one axis has no magnitude there; its weight is then ~0)
        m_a = abs(ea.omega_deg_s) if self._along_calibrated else _magnitude(self._dec_along, oa) if ea.valid else math.nan
        m_c = abs(ec.omega_deg_s)
        for m, w in ((m_a, wa), (m_c, wc)):
            if math.isfinite(m):
                num += w * m
                den += w
        if den < MIN_SPEED_WEIGHT:
            return Flow2D.invalid(Invalid.OUT_OF_RANGE, t_s, index)
        speed = num / den
        off_axis_deg = math.degrees(min(abs(phi) % (math.pi / 2), math.pi / 2 - abs(phi) % (math.pi / 2)))
        speed *= self.config.gain(off_axis_deg, speed)
        along, cross = speed * math.cos(phi), speed * math.sin(phi)
        conf = self._confidence(max(ev_a - self._floor_along, ev_c - self._floor_cross), f_tex, math.hypot(di_a, di_c),
                                along, cross, before)  # fmt: skip
        return Flow2D(along, cross, True, None, conf, math.degrees(phi), speed, di_a, di_c, t_s, index)

    def _texture_factor(self, kappa: float) -> float:
        """0 up to white noise's sharpness plus its margin (or undefined), 1 at ``kappa_texture``."""
        if not math.isfinite(kappa):
            return 0.0
        zero = KAPPA_NOISE + KAPPA_MARGIN
        return min(1.0, max(0.0, (kappa - zero) / (self.config.kappa_texture - zero)))

    def _confidence(self, evidence_above: float, f_tex: float, di_norm: float, along: float, cross: float,
                    before: tuple[float, float] | None) -> float:  # fmt: skip
        """``f_evidence f_texture f_direction f_time``: the stronger instance's motion evidence
        above its gate (as ``certainty``'s f_motion); the weaker axis's texture factor; the
        direction's sampling spread ``sigma_DI / |DI|`` (0.5 at ``DIRECTION_HALF_RAD``); the
        agreement with the flow one window earlier (0.5 when it changed by half its speed
        plus ``TIME_ABS_DEG_S``; 1 when there is none)."""
        f_ev = min(1.0, max(0.0, evidence_above) / (1.0 - min(self._floor_along, self._floor_cross)))
        spread = self._sigma_di / di_norm if di_norm > 0.0 else math.inf
        f_dir = 1.0 / (1.0 + (spread / DIRECTION_HALF_RAD) ** 2)
        f_time = 1.0
        if before is not None:
            change = math.hypot(along - before[0], cross - before[1])
            x = change / (TIME_REL * max(math.hypot(along, cross), math.hypot(*before)) + TIME_ABS_DEG_S)
            f_time = 1.0 / (1.0 + x * x)
        return min(1.0, max(0.0, f_ev * f_tex * f_dir * f_time))


def _magnitude(decoder: CalibratedDecoder, o: np.ndarray) -> float:
    """The calibrated decoder's speed for a window aggregate, unsigned (NaN: not decoded)."""
    d = decoder.decode(o)
    return abs(d.omega_deg_s) if d.reason is None and math.isfinite(d.omega_deg_s) else math.nan


def _layers(c: AVDMConfig) -> AVDMConfig:
    """A config with the decoder's kind left out (the layers and the tables compared)."""
    return dataclasses.replace(c, decoder=dataclasses.replace(c.decoder, kind=DecoderKind.CALIBRATED))
