"""Decoding layer: from the texture and motion layers' window means to deg/s.

Two decoders share the model's layers and differ only here.

``paper`` (eq 9): ``omega = a * lambda^b * (1 + C) / (2 C) * sqrt(R)`` with the spatial
period from the boundary count and the Michelson contrast of the frame.

``calibrated`` (this project's): the paper's factor ``lambda^b (1+C)/(2C)`` stands for
``1 / sqrt(G)``, the inverse of the texture's spatial-gradient energy *if* the texture is a
sine grating whose brightest value is 1. The texture layer here measures ``G`` directly: the
rectified product of neighbouring spatial derivatives, the spatial counterpart of the
correlators' ``P(y) P(y+1)``. For slow motion ``P ~ -h omega dt dI/dx`` (``h`` the DC gain of
the persistence filter), so

    q = phi / (dt h sqrt(1 - alpha)) * sqrt(R / G)  ->  omega

for any contrast and brightness (exactly: numerator and denominator scale alike), with no
fitted constant. At speed the delay samples the texture's autocorrelation at lag
``phi - omega tau`` rather than ``phi``, and the persistence filter rolls the temporal
frequency off, so q bends away from omega differently for smooth textures (sine gratings)
and for edges (square gratings). A table fitted on gratings (``avdm-uav fit``) maps q back
to omega, monotone per period node and interpolated in log period, once for each texture
class; the two results are blended by where the frame's sharpness
``kappa = G / <g^2>`` (the neighbour correlation of the spatial derivative) lies between
the classes' sharpness at that period.

The calibrated decoder is also direction-selective, which eq 6 with alpha = 0.25 is only in
part: its response is the stronger arm minus alpha times the weaker (the same for either
direction), and the sign of omega is the sign of the direction index
``(pref - null) / (pref + null)`` when that clears ``direction_deadband`` (inside it the
motion is taken as preferred, the direction a forward-flying camera sees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from avdm_common.errors import ConfigError
from avdm_uav.model import kernels as K
from avdm_uav.model.config import AVDMConfig, CalibrationTable, DecoderKind
from avdm_uav.model.estimate import Invalid


@dataclass(frozen=True, slots=True)
class Decoded:
    omega_deg_s: float
    reason: Invalid | None
    contrast: float
    period_deg: float
    response: float


def michelson(lo: float, hi: float) -> float:
    """Eq 2; NaN for a black frame (Imax + Imin == 0)."""
    total = hi + lo
    return (hi - lo) / total if total > 0.0 else math.nan


def contrast_gate(contrast: float, min_contrast: float) -> Invalid | None:
    """Why a frame's contrast rules out an estimate (black frame, or too low), else None."""
    if math.isnan(contrast):
        return Invalid.BLACK_FRAME
    if contrast < min_contrast or contrast <= 0.0:
        return Invalid.LOW_CONTRAST
    return None


def period_from_boundaries(boundaries_per_line: float, rows: int, pixel_pitch_deg: float) -> float:
    """Spatial period in degrees from binarised boundaries per line along the motion axis.

    A line of ``rows`` ommatidia spans ``(rows - 1) * phi`` degrees between the first and
    last optical axes; a period holds two boundaries.
    """
    if boundaries_per_line <= 0.0:
        return math.nan
    return 2.0 * (rows - 1) * pixel_pitch_deg / boundaries_per_line


class Decoder:
    """Base: the checks both decoders make, in order, and the shared outputs."""

    def __init__(self, config: AVDMConfig, rows: int) -> None:
        self.config = config
        self.rows = rows
        self.alpha = config.alpha
        self.min_contrast = config.min_contrast
        _check_fitted_camera(config)

    def decode(self, out: np.ndarray) -> Decoded:
        """Decode a window aggregate (``kernels.S_*`` columns) into omega and its inputs."""
        o = out.tolist()
        contrast = michelson(o[K.S_IMIN], o[K.S_IMAX])
        period = period_from_boundaries(o[K.S_BOUNDARIES], self.rows, self.config.pixel_pitch_deg)
        response = self._response(o[K.S_CORR_PREF], o[K.S_CORR_NULL])
        gate = contrast_gate(contrast, self.min_contrast)
        if gate is not None:
            return Decoded(math.nan, gate, contrast, period, response)
        if math.isnan(period):
            return Decoded(math.nan, Invalid.NO_BOUNDARIES, contrast, period, response)
        if not response > 0.0:
            return Decoded(math.nan, Invalid.NON_POSITIVE_RESPONSE, contrast, period, response)
        omega, reason = self._omega(o, contrast, period, response)
        return Decoded(omega if reason is None else math.nan, reason, contrast, period, response)

    def _response(self, pref: float, null: float) -> float:
        """R of eq 6 averaged: the preferred arm minus alpha times the null arm."""
        return pref - self.alpha * null

    def _omega(self, o: list[float], contrast: float, period: float, response: float) -> tuple[float, Invalid | None]:
        raise NotImplementedError


class PaperDecoder(Decoder):
    """Eq 9 with the configured (a, b)."""

    def _omega(self, o: list[float], contrast: float, period: float, response: float) -> tuple[float, Invalid | None]:
        d = self.config.decoder
        return paper_omega(d.a, d.b, period, contrast, response), None


def paper_omega(a: float, b: float, period_deg: float, contrast: float, response: float) -> float:
    return a * period_deg**b * (1.0 + contrast) / (2.0 * contrast) * math.sqrt(response)


class CalibratedDecoder(Decoder):
    """sqrt(R / G) in deg/s through the fitted monotone tables, blended by sharpness."""

    def __init__(self, config: AVDMConfig, rows: int) -> None:
        super().__init__(config, rows)
        table = config.decoder.table
        if table is None:
            raise ConfigError("decoder.table: the calibrated decoder needs a fitted table; run `avdm-uav fit`")
        self.table = BlendedTable(table)
        sat = config.decoder.saturation
        self.saturation = (
            K.EMPTY_SATURATION
            if sat is None
            else K.pack_saturation(sat.sharpness_nodes, sat.kappa_nodes, sat.q_nodes_deg_s, sat.log_ratio)
        )
        self.q_scale = normalised_response_scale(config)
        self.deadband = config.decoder.direction_deadband

    def _response(self, pref: float, null: float) -> float:
        """The stronger arm minus alpha times the weaker: the same for either direction."""
        return max(pref, null) - self.alpha * min(pref, null)

    def _gradients(self, o: list[float]) -> tuple[float, float]:
        """The window's gradient energies (``S_GRAD``, ``S_GRAD_SQ``) the table reads."""
        return o[K.S_GRAD], o[K.S_GRAD_SQ]

    def _omega(self, o: list[float], contrast: float, period: float, response: float) -> tuple[float, Invalid | None]:
        grad, grad_sq = self._gradients(o)
        if not (grad > 0.0 and grad_sq > 0.0):
            return math.nan, Invalid.NO_BOUNDARIES
        q = self.q_scale * math.sqrt(response / grad)
        omega = self.table.omega(period, q, grad / grad_sq)
        pref, null = o[K.S_CORR_PREF], o[K.S_CORR_NULL]
        if self.saturation[0] > 0:  # the correction for natural textures (config.SaturationTable)
            omega *= K.saturation_factor(pref, null, o[K.S_CROSS], grad / grad_sq, math.log(q), self.saturation)
        direction_index = (pref - null) / (pref + null)
        return (-omega if direction_index < -self.deadband else omega), None


def normalised_response_scale(config: AVDMConfig) -> float:
    """phi / (dt h sqrt(1 - alpha)): turns sqrt(R / G) into deg/s for slow motion."""
    gain = 1.0 / (1.0 - sum(config.persistence_coefficients))
    dt = config.frame_interval_s
    return config.pixel_pitch_deg / (dt * gain * math.sqrt(1.0 - config.alpha))


def normalised_response(config: AVDMConfig, out: np.ndarray) -> tuple[float, float]:
    """(q, sharpness) of the calibrated decoder for a window aggregate (NaN if undefined)."""
    pref, null = float(out[K.S_CORR_PREF]), float(out[K.S_CORR_NULL])
    response = max(pref, null) - config.alpha * min(pref, null)
    grad, grad_sq = float(out[K.S_GRAD]), float(out[K.S_GRAD_SQ])
    if not (response > 0.0 and grad > 0.0 and grad_sq > 0.0):
        return math.nan, math.nan
    return normalised_response_scale(config) * math.sqrt(response / grad), grad / grad_sq


class BlendedTable:
    """The calibrated table packed for the compiled lookup (``kernels.calibrated_omega``)."""

    MIN_SEPARATION = 0.02  # classes closer in sharpness than this count as one

    def __init__(self, table: CalibrationTable) -> None:
        self.log_periods = np.log(np.asarray(table.period_nodes_deg, np.float64))
        self.log_w = np.log(np.asarray(table.omega_nodes_deg_s, np.float64))
        n_p, n_w = len(table.period_nodes_deg), len(table.omega_nodes_deg_s)
        self.tab = np.zeros((2, n_p, n_w + 2))
        for c, curves in enumerate((table.smooth, table.edges)):
            for i, row in enumerate(curves.response_deg_s):
                self.tab[c, i, 0] = len(row)
                self.tab[c, i, 1] = curves.sharpness[i]
                self.tab[c, i, 2 : 2 + len(row)] = np.log(row)

    def omega(self, period_deg: float, q_deg_s: float, sharpness: float) -> float:
        return float(
            K.calibrated_omega(
                math.log(period_deg), math.log(q_deg_s), sharpness, self.log_periods, self.log_w, self.tab, self.MIN_SEPARATION
            )
        )


def make_decoder(config: AVDMConfig, rows: int) -> Decoder:
    """The decoder of one AVDM instance. A ``multiscale`` config gives the calibrated decoder
    here: one instance is one scale; ``avdm_uav.model.multiscale.MultiscaleAVDM`` (detector
    ``avdm-ms``) composes the scales."""
    if config.decoder.kind in (DecoderKind.CALIBRATED, DecoderKind.MULTISCALE):
        return CalibratedDecoder(config, rows)
    return PaperDecoder(config, rows)


def _check_fitted_camera(config: AVDMConfig) -> None:
    """A fitted decoder only holds for the pitch, rate and delay it was fitted for."""
    d = config.decoder
    checks = (
        ("pixel_pitch_deg", d.fitted_pixel_pitch_deg, config.pixel_pitch_deg),
        ("frame_rate_hz", d.fitted_frame_rate_hz, config.frame_rate_hz),
        ("tau_s", d.fitted_tau_s, config.tau_s),
    )
    for key, fitted, actual in checks:
        if fitted is not None and not math.isclose(fitted, actual, rel_tol=1e-6):
            raise ConfigError(
                f"decoder.fitted_{key}: the decoder was fitted for {key} = {fitted} but the model "
                f"runs at {actual}; refit it for this camera with `avdm-uav fit`"
            )
