"""Where the shipped configs live (the repository's ``configs/``)."""

from __future__ import annotations

from pathlib import Path

from avdm_common.errors import ConfigError

REPO_ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO_ROOT / "configs"
DEFAULT_AVDM_CONFIG = CONFIG_DIR / "avdm.yaml"
DEFAULT_PEERS_CONFIG = CONFIG_DIR / "peers.yaml"
SCENARIO_DIR = CONFIG_DIR / "scenarios"


def shipped(path: Path) -> Path:
    """A shipped config file, or a clear error if this install does not have ``configs/``."""
    if not path.is_file():
        raise ConfigError(
            f"{path}: shipped config not found; run from a checkout installed with `pip install -e .` or pass the file explicitly"
        )
    return path
