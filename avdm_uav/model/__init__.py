"""The Angular Velocity Decoding Model (Wang et al.), a pure numeric core.

from avdm_uav.model import AVDM, AVDMConfig
model = AVDM(AVDMConfig.from_yaml("configs/avdm.yaml"), shape=(66, 60))
estimate = model.step(frame, t_s=0.005)
"""

from __future__ import annotations

from avdm_uav.model.avdm import AVDM
from avdm_uav.model.config import AVDMConfig, CalibrationTable, DecoderConfig, DecoderKind
from avdm_uav.model.estimate import Estimate, Invalid

__all__ = ["AVDM", "AVDMConfig", "CalibrationTable", "DecoderConfig", "DecoderKind", "Estimate", "Invalid"]
