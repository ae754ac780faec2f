"""Configuration of the AVDM: Table 1 of the paper, the eye, and the decoder.

Frozen dataclasses loaded from YAML by :meth:`AVDMConfig.from_yaml` (unknown keys and bad
values are errors that name the key) or built with keywords. Time constants are physical:
``tau_s`` in seconds and ``frame_rate_hz`` in Hz; the delay in frames is derived.
"""

from __future__ import annotations

import dataclasses
import enum
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

from avdm_common.configio import build, load_yaml, require
from avdm_common.errors import ConfigError

# The paper's decoding constants (Table 1, eq 9); fitted for the authors' Matlab set-up.
PAPER_A = 48.84
PAPER_B = 1.0
PAPER_TAU_S = 0.08


class DecoderKind(enum.StrEnum):
    PAPER = "paper"  # eq 9: a * lambda^b * (1+C)/(2C) * sqrt(R)
    CALIBRATED = "calibrated"  # sqrt(R / G) through a fitted monotone table (see decoder.py)
    MULTISCALE = "multiscale"  # the calibrated decoder at several pitches, chosen per frame (see multiscale.py)


@dataclass(frozen=True)
class TextureCurves:
    """The calibrated decoder's curves for one class of texture.

    ``response_deg_s[i][j]`` is the mean normalised response q measured at period node i
    and speed node j; a row may stop short of the last speed node where the response
    stopped rising (saturation): faster motion cannot be told apart at that period.
    ``sharpness[i]`` is the texture's mean sharpness kappa at period node i.
    """

    sharpness: tuple[float, ...]
    response_deg_s: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class CalibrationTable:
    """Monotone maps from q to omega per period node, for smooth and for edged textures.

    ``smooth`` was measured on sine gratings, ``edges`` on square gratings; a texture is
    decoded with both and the results blended by where its sharpness lies between theirs.
    """

    period_nodes_deg: tuple[float, ...]
    omega_nodes_deg_s: tuple[float, ...]
    smooth: TextureCurves
    edges: TextureCurves

    def __post_init__(self) -> None:
        p, w = self.period_nodes_deg, self.omega_nodes_deg_s
        require(
            len(p) >= 1 and p[0] > 0 and all(b > a for a, b in itertools.pairwise(p)),
            "period_nodes_deg",
            "must be positive and increasing",
        )
        require(
            len(w) >= 2 and w[0] > 0 and all(b > a for a, b in itertools.pairwise(w)),
            "omega_nodes_deg_s",
            "must be positive and increasing (two or more)",
        )
        for cname in ("smooth", "edges"):
            curves: TextureCurves = getattr(self, cname)
            require(len(curves.sharpness) == len(p), f"{cname}.sharpness", f"needs one value per period node ({len(p)})")
            require(all(0.0 < k <= 1.0 for k in curves.sharpness), f"{cname}.sharpness", "values must be in (0, 1]")
            q = curves.response_deg_s
            require(len(q) == len(p), f"{cname}.response_deg_s", f"needs one row per period node ({len(p)}), got {len(q)}")
            for i, row in enumerate(q):
                key = f"{cname}.response_deg_s[{i}]"
                require(2 <= len(row) <= len(w), key, f"needs 2 to {len(w)} values, got {len(row)}")
                require(
                    row[0] > 0 and all(b > a for a, b in itertools.pairwise(row)), key, "must be positive and strictly increasing"
                )


@dataclass(frozen=True)
class SaturationTable:
    """One scale's correction of its calibrated table for textures unlike gratings.

    The table is indexed by the texture's period estimate and fitted on gratings; a broadband
    texture (1/f noise, dots, grass) with the same period estimate decorrelates faster or
    slower than the grating it is decoded as, so once its image moves about a pixel per frame
    the table over- or under-corrects its saturation (at 30 frames/s natural ground read
    17-21 % fast at 220 deg/s). The correction is indexed by what the window measures:
    the sharpness ``G / <g^2>``, the coherence ``kappa = (S - X) / (S + X)`` and ``log q``.
    ``log_ratio`` holds ``log(omega / omega_table)`` at every node, sharpness slowest, then
    kappa, then q (row-major, flat), fitted by ``avdm-uav fit`` on gratings and on natural
    textures of the fit's own seeds, a kernel average that falls to 0 (no correction) away
    from what the fit saw. Looked up trilinearly, clamped to the nodes."""

    sharpness_nodes: tuple[float, ...]
    kappa_nodes: tuple[float, ...]
    q_nodes_deg_s: tuple[float, ...]
    log_ratio: tuple[float, ...]

    def __post_init__(self) -> None:
        for key in ("sharpness_nodes", "kappa_nodes", "q_nodes_deg_s"):
            v = getattr(self, key)
            require(
                len(v) >= 2 and all(math.isfinite(x) for x in v) and all(b > a for a, b in itertools.pairwise(v)),
                key,
                "must be finite and increasing (two or more)",
            )
        require(self.q_nodes_deg_s[0] > 0, "q_nodes_deg_s", "must be positive")
        n = len(self.sharpness_nodes) * len(self.kappa_nodes) * len(self.q_nodes_deg_s)
        require(len(self.log_ratio) == n, "log_ratio", f"needs one value per node ({n}), got {len(self.log_ratio)}")
        require(all(math.isfinite(x) and abs(x) < 5.0 for x in self.log_ratio), "log_ratio", "values must be finite, |x| < 5")


@dataclass(frozen=True)
class MultiscaleConfig:
    """The multiscale decoder (``avdm_uav/model/multiscale.py``): the model run on the frame
    box-pooled ``k x k`` for each ``k`` in ``factors`` (pitch ``k phi``), each scale with the
    calibrated decoder and its own table, blended per frame toward the finest scale on which
    the image moves at most ``max_shift_px`` of that scale's pixels per frame and whose
    pixels are at most ``1 / min_period_px`` of the texture's period."""

    factors: tuple[int, ...] = (1, 2, 4)  # pooling factors, increasing, the first 1
    max_shift_px: float = 0.5  # displacement per frame, in the scale's pixels, a scale is trusted to
    min_period_px: float = 4.5  # a scale is used only for textures at least this many of its pixels per period
    min_rows: int = 10  # a scale needs this many pooled rows (coarser factors are dropped for small frames)
    tables: tuple[CalibrationTable, ...] = ()  # one per factor, fitted on pooled frames (`avdm-uav fit`)
    saturation: tuple[SaturationTable, ...] = ()  # one per factor (or none): the tables' correction for natural textures

    def __post_init__(self) -> None:
        f = self.factors
        require(len(f) >= 1 and f[0] == 1, "factors", f"must start with 1, got {f}")
        require(all(b > a for a, b in itertools.pairwise(f)), "factors", f"must increase, got {f}")
        require(_positive(self.max_shift_px), "max_shift_px", f"must be > 0, got {self.max_shift_px}")
        require(_positive(self.min_period_px), "min_period_px", f"must be > 0, got {self.min_period_px}")
        require(8 <= self.min_rows <= 4096, "min_rows", f"must be in 8..4096, got {self.min_rows}")
        require(len(self.tables) in (0, len(f)), "tables", f"needs one table per factor ({len(f)}), got {len(self.tables)}")
        require(
            len(self.saturation) in (0, len(self.tables)),
            "saturation",
            f"needs one correction per table ({len(self.tables)}), got {len(self.saturation)}",
        )


@dataclass(frozen=True)
class DecoderConfig:
    """How the response is turned into deg/s, and what camera the fit was made for."""

    kind: DecoderKind = DecoderKind.PAPER
    a: float = PAPER_A  # eq 9 scale, deg/s per (deg^b * sqrt(response))
    b: float = PAPER_B  # eq 9 exponent of the spatial period
    table: CalibrationTable | None = None  # for kind: calibrated
    saturation: SaturationTable | None = None  # calibrated: the table's correction for natural textures (a multiscale scale's)
    direction_deadband: float = 0.01  # calibrated: |direction index| below this counts as preferred
    multiscale: MultiscaleConfig | None = None  # for kind: multiscale
    fitted_pixel_pitch_deg: float | None = None  # the eye the fit was made for; None: paper values
    fitted_frame_rate_hz: float | None = None
    fitted_tau_s: float | None = None
    fitted_by: str | None = None  # the command that produced the fit

    def __post_init__(self) -> None:
        require(math.isfinite(self.a) and self.a > 0, "a", f"must be > 0, got {self.a}")
        require(math.isfinite(self.b), "b", f"must be finite, got {self.b}")
        require(0.0 <= self.direction_deadband < 1.0, "direction_deadband", "must be in [0, 1)")


@dataclass(frozen=True)
class AVDMConfig:
    """All parameters of the model (Table 1) and of the eye it looks through."""

    rows: int = 66  # ommatidia along the motion axis (image rows; scene moves top -> bottom)
    cols: int = 60  # ommatidia across it
    pixel_pitch_deg: float = 2.0  # phi: angle between neighbouring ommatidia
    frame_rate_hz: float = 200.0  # frames per second the model is fed
    tau_s: float = 0.005  # correlator delay; one frame at 200 Hz (the paper's 0.08 s fails)
    alpha: float = 0.25  # balance of the HR-balanced detector (Zanker 1999)
    persistence_steps: int = 10  # m: frames the persistence of luminance change lasts (eq 3)
    persistence_mu: float = 1.0  # mu of p_i = 1 / (1 + exp(mu i)) (eq 4)
    window_s: float = 0.05  # response and texture averaged over this window
    min_contrast: float = 0.02  # below this Michelson contrast the estimate is invalid
    timestamp_tolerance: float = 0.5  # a frame interval may be off by this fraction
    gap_fill_max_frames: int = 3  # a gap of up to this many missed frames is bridged (0: every gap restarts)
    gap_taint_frames: int = 2  # frames after a bridged gap left out of the window (their motion layer holds the blend)
    decoder: DecoderConfig = field(default_factory=DecoderConfig)

    def __post_init__(self) -> None:
        require(self.rows >= 8, "rows", f"need at least 8 rows along the motion axis, got {self.rows}")
        require(self.cols >= 1, "cols", f"must be >= 1, got {self.cols}")
        require(_positive(self.pixel_pitch_deg), "pixel_pitch_deg", f"must be > 0, got {self.pixel_pitch_deg}")
        require(_positive(self.frame_rate_hz), "frame_rate_hz", f"must be > 0, got {self.frame_rate_hz}")
        require(_positive(self.tau_s), "tau_s", f"must be > 0, got {self.tau_s}")
        require(0.0 <= self.alpha < 1.0, "alpha", f"must be in [0, 1), got {self.alpha}")
        require(0 <= self.persistence_steps <= 100, "persistence_steps", f"must be in 0..100, got {self.persistence_steps}")
        require(_positive(self.persistence_mu), "persistence_mu", f"must be > 0, got {self.persistence_mu}")
        require(_positive(self.window_s), "window_s", f"must be > 0, got {self.window_s}")
        require(0.0 <= self.min_contrast < 1.0, "min_contrast", f"must be in [0, 1), got {self.min_contrast}")
        require(0.0 < self.timestamp_tolerance < 1.0, "timestamp_tolerance", "must be in (0, 1)")
        require(0 <= self.gap_fill_max_frames <= 10, "gap_fill_max_frames", f"must be in 0..10, got {self.gap_fill_max_frames}")
        require(0 <= self.gap_taint_frames <= 10, "gap_taint_frames", f"must be in 0..10, got {self.gap_taint_frames}")
        frames = self.tau_s * self.frame_rate_hz
        require(
            round(frames) >= 1 and abs(frames - round(frames)) <= 0.1 * max(1, round(frames)),
            "tau_s",
            f"{self.tau_s} s is not a whole number of frames at {self.frame_rate_hz} Hz "
            f"({frames:.2f} frames); the delay is a pure delay of whole frames",
        )

    # Derived quantities -------------------------------------------------------------
    @property
    def delay_frames(self) -> int:
        return round(self.tau_s * self.frame_rate_hz)

    @property
    def window_frames(self) -> int:
        return max(1, round(self.window_s * self.frame_rate_hz))

    @property
    def frame_interval_s(self) -> float:
        return 1.0 / self.frame_rate_hz

    @property
    def persistence_coefficients(self) -> tuple[float, ...]:
        """p_i for i = 1..m (eq 4)."""
        return tuple(1.0 / (1.0 + math.exp(self.persistence_mu * i)) for i in range(1, self.persistence_steps + 1))

    @property
    def warm_up_frames(self) -> int:
        """Frames after a reset before the first valid estimate.

        The lamina's history (``max(m, delay)`` frames) must fill, then the window.
        """
        return max(self.persistence_steps, self.delay_frames) + self.window_frames

    # Loading ------------------------------------------------------------------------
    @classmethod
    def from_yaml(cls, path: str | Path) -> AVDMConfig:
        """Load a config file; errors name the file and the key."""
        data = load_yaml(path)
        data = data.get("avdm", data) if isinstance(data.get("avdm"), dict) else data
        try:
            return build(cls, data)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None

    @classmethod
    def preset(cls, name: str) -> AVDMConfig:
        """A named preset: ``default`` (one-frame delay, paper decoder) or ``paper``."""
        presets = {"default": cls(), "paper": cls(tau_s=PAPER_TAU_S)}
        if name not in presets:
            raise ConfigError(f"preset: unknown {name!r}; available: {', '.join(presets)}")
        return presets[name]

    def with_camera(self, pixel_pitch_deg: float, frame_rate_hz: float, rows: int, cols: int) -> AVDMConfig:
        """The same model for another eye (derived from a camera config)."""
        return dataclasses.replace(self, pixel_pitch_deg=pixel_pitch_deg, frame_rate_hz=frame_rate_hz, rows=rows, cols=cols)


def _positive(x: float) -> bool:
    return math.isfinite(x) and x > 0
