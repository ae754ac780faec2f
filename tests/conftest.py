from __future__ import annotations

from pathlib import Path

import pytest

from avdm_uav.model import AVDMConfig

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"


@pytest.fixture(scope="session")
def shipped_config() -> AVDMConfig:
    """The shipped, fitted model config (calibrated decoder)."""
    return AVDMConfig.from_yaml(CONFIGS / "avdm.yaml")
