"""Parameters of the peer detectors (``configs/peers.yaml``)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from avdm_common.configio import build, load_yaml, require
from avdm_common.errors import ConfigError


@dataclass(frozen=True)
class PowerLaw:
    """omega = a * x^b: how a peer's response x becomes deg/s (fitted by ``avdm-uav fit``)."""

    a: float = 1.0
    b: float = 0.5
    fitted_by: str | None = None

    def __post_init__(self) -> None:
        require(math.isfinite(self.a) and self.a > 0, "a", f"must be > 0, got {self.a}")
        require(math.isfinite(self.b), "b", f"must be finite, got {self.b}")


@dataclass(frozen=True)
class HRConfig:
    """Hassenstein-Reichardt correlator, fully opponent, low-pass delay."""

    highpass_s: float = 0.05  # photoreceptor high-pass time constant (removes the mean)
    lowpass_s: float = 0.01  # the delay filter: first-order low-pass time constant
    decoder: PowerLaw = field(default_factory=PowerLaw)

    def __post_init__(self) -> None:
        require(self.highpass_s > 0, "highpass_s", "must be > 0")
        require(self.lowpass_s > 0, "lowpass_s", "must be > 0")


@dataclass(frozen=True)
class HRBalancedConfig:
    """Zanker's HR-balanced detector: pure delay, partial opponency alpha."""

    highpass_s: float = 0.05
    tau_s: float = 0.005  # pure delay (whole frames)
    alpha: float = 0.25
    decoder: PowerLaw = field(default_factory=PowerLaw)

    def __post_init__(self) -> None:
        require(self.highpass_s > 0, "highpass_s", "must be > 0")
        require(self.tau_s > 0, "tau_s", "must be > 0")
        require(0 <= self.alpha <= 1, "alpha", "must be in [0, 1]")


@dataclass(frozen=True)
class CHRConfig:
    """Cope et al. 2016: ratio of two HR-balanced detectors with different delays."""

    highpass_s: float = 0.05
    tau_fast_s: float = 0.005
    tau_slow_s: float = 0.015
    alpha: float = 0.25
    decoder: PowerLaw = field(default_factory=PowerLaw)

    def __post_init__(self) -> None:
        require(self.highpass_s > 0, "highpass_s", "must be > 0")
        require(0 < self.tau_fast_s < self.tau_slow_s, "tau_slow_s", "must exceed tau_fast_s > 0")
        require(0 <= self.alpha <= 1, "alpha", "must be in [0, 1]")


@dataclass(frozen=True)
class FarnebackConfig:
    """OpenCV dense optical flow (cv2.calcOpticalFlowFarneback) parameters."""

    pyr_scale: float = 0.5
    levels: int = 3
    winsize: int = 15
    iterations: int = 3
    poly_n: int = 5
    poly_sigma: float = 1.2
    border_px: int = 4  # flow this close to the image edge is not averaged

    def __post_init__(self) -> None:
        require(0 < self.pyr_scale < 1, "pyr_scale", "must be in (0, 1)")
        require(self.levels >= 1, "levels", "must be >= 1")
        require(self.winsize >= 3, "winsize", "must be >= 3")
        require(self.iterations >= 1, "iterations", "must be >= 1")
        require(self.poly_n in (5, 7), "poly_n", "must be 5 or 7")
        require(self.border_px >= 0, "border_px", "must be >= 0")


@dataclass(frozen=True)
class PeersConfig:
    hr: HRConfig = field(default_factory=HRConfig)
    hr_balanced: HRBalancedConfig = field(default_factory=HRBalancedConfig)
    c_hr: CHRConfig = field(default_factory=CHRConfig)
    farneback: FarnebackConfig = field(default_factory=FarnebackConfig)

    def for_frame_rate(self, frame_rate_hz: float) -> PeersConfig:
        """The same detectors with their pure delays rounded to whole frames at this rate (at
        least one; C-HR's slow delay at least one frame longer than its fast one).

        ``get_detector`` applies this to every detector it builds. The frame counts are
        rounded as the detectors round them (``round(tau_s * frame_rate_hz)``), so a delay
        they accepted before keeps its number of frames."""
        dt = 1.0 / frame_rate_hz

        def frames(tau_s: float, at_least: int = 1) -> int:
            return max(at_least, round(tau_s * frame_rate_hz))

        def same(a: float, b: float) -> bool:
            return math.isclose(a, b, rel_tol=1e-9)

        n_fast = frames(self.c_hr.tau_fast_s)
        tau = frames(self.hr_balanced.tau_s) * dt
        fast = n_fast * dt
        slow = frames(self.c_hr.tau_slow_s, n_fast + 1) * dt
        if same(tau, self.hr_balanced.tau_s) and same(fast, self.c_hr.tau_fast_s) and same(slow, self.c_hr.tau_slow_s):
            return self
        return dataclasses.replace(
            self,
            hr_balanced=dataclasses.replace(self.hr_balanced, tau_s=tau),
            c_hr=dataclasses.replace(self.c_hr, tau_fast_s=fast, tau_slow_s=slow),
        )

    @classmethod
    def from_yaml(cls, path: str | Path) -> PeersConfig:
        try:
            return build(cls, load_yaml(path))
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
