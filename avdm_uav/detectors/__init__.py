"""Registry of angular-velocity detectors sharing ``step(frame, t_s) -> Estimate``.

    from avdm_uav.detectors import get_detector, available_detectors
    det = get_detector("hr-balanced", config, peers)

``avdm`` is the paper's decoder (eq 9), ``avdm-cal`` this project's calibrated decoder on
the same model layers, ``avdm-ms`` the multiscale decoder (the calibrated decoder at several
pitches, ``avdm_uav/model/multiscale.py``); ``hr``, ``hr-balanced``, ``c-hr`` and ``farneback`` are the peers.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from avdm_uav.detectors.base import Detector
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.model import AVDM, AVDMConfig, DecoderKind

__all__ = ["DETECTORS", "Detector", "available_detectors", "get_detector", "shipped_peers"]

Factory = Callable[[AVDMConfig, PeersConfig, "tuple[int, int] | None"], Detector]


def _avdm(kind: DecoderKind, name: str) -> Factory:
    def make(config: AVDMConfig, peers: PeersConfig, shape: tuple[int, int] | None) -> Detector:
        decoder = dataclasses.replace(config.decoder, kind=kind)
        model = AVDM(dataclasses.replace(config, decoder=decoder), shape)
        model.name = name
        return model

    return make


def _avdm_ms(config: AVDMConfig, peers: PeersConfig, shape: tuple[int, int] | None) -> Detector:
    from avdm_uav.model.multiscale import MultiscaleAVDM

    return MultiscaleAVDM(config, shape)


def _hr(config: AVDMConfig, peers: PeersConfig, shape: tuple[int, int] | None) -> Detector:
    from avdm_uav.detectors.correlators import HR

    return HR(config, peers.hr, shape)


def _hr_balanced(config: AVDMConfig, peers: PeersConfig, shape: tuple[int, int] | None) -> Detector:
    from avdm_uav.detectors.correlators import HRBalanced

    return HRBalanced(config, peers.hr_balanced, shape)


def _c_hr(config: AVDMConfig, peers: PeersConfig, shape: tuple[int, int] | None) -> Detector:
    from avdm_uav.detectors.correlators import CHR

    return CHR(config, peers.c_hr, shape)


def _farneback(config: AVDMConfig, peers: PeersConfig, shape: tuple[int, int] | None) -> Detector:
    from avdm_uav.detectors.farneback import Farneback

    return Farneback(config, peers.farneback, shape)


DETECTORS: dict[str, Factory] = {
    "avdm": _avdm(DecoderKind.PAPER, "avdm"),
    "avdm-cal": _avdm(DecoderKind.CALIBRATED, "avdm-cal"),
    "avdm-ms": _avdm_ms,
    "hr": _hr,
    "hr-balanced": _hr_balanced,
    "c-hr": _c_hr,
    "farneback": _farneback,
}


def available_detectors() -> tuple[str, ...]:
    return tuple(DETECTORS)


def get_detector(
    name: str,
    config: AVDMConfig | None = None,
    peers: PeersConfig | None = None,
    shape: tuple[int, int] | None = None,
) -> Detector:
    """A new detector by registry name; unknown names raise ValueError listing the names.

    Without ``peers`` the peers' shipped fits (``configs/peers.yaml``) are used. The peers'
    pure delays are rounded to whole frames at the model's frame rate
    (:meth:`PeersConfig.for_frame_rate`; a no-op where they already are, as at 200 Hz)."""
    try:
        factory = DETECTORS[name]
    except KeyError:
        raise ValueError(f"unknown detector {name!r}; available: {', '.join(DETECTORS)}") from None
    config = config if config is not None else AVDMConfig()
    peers = peers if peers is not None else shipped_peers()
    return factory(config, peers.for_frame_rate(config.frame_rate_hz), shape)


def shipped_peers() -> PeersConfig:
    """The peers' fits shipped in ``configs/peers.yaml`` (unfitted defaults without it)."""
    from avdm_uav.paths import DEFAULT_PEERS_CONFIG

    return PeersConfig.from_yaml(DEFAULT_PEERS_CONFIG) if DEFAULT_PEERS_CONFIG.is_file() else PeersConfig()
