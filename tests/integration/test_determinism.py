"""Bit-identical results whatever the compilation: a fresh JIT and numba's cache agree."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = """
import numpy as np
from avdm_uav.model import AVDM, AVDMConfig
from avdm_uav.stimuli import Eye, Grating, Waveform, grating_frames
cfg = AVDMConfig.from_yaml("configs/avdm.yaml").with_camera(2.0, 200.0, 30, 60)
frames = (grating_frames(Grating(30.0, 250.0, 0.6, Waveform.SQUARE, 1, 10.0), Eye(), 60) * 255).astype(np.uint8)[:, 18:48]
floats = grating_frames(Grating(40.0, 300.0, 0.4, Waveform.SINE, 1, 5.0), Eye(), 60)[:, 18:48]
for stack in (frames, floats):
    m = AVDM(cfg, (30, 60))
    for f in stack:
        e = m.step(np.ascontiguousarray(f))
    print(repr(e.omega_deg_s), m.window_aggregate().tobytes().hex())
"""


@pytest.mark.slow
def test_that_a_fresh_compile_and_a_cached_one_give_the_same_bits(tmp_path: Path) -> None:
    repo = Path(__file__).resolve().parents[2]
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    runs = [subprocess.run([sys.executable, "-c", SCRIPT], cwd=repo, env=env, capture_output=True, text=True, timeout=300)
            for _ in range(2)]  # fmt: skip
    for r in runs:
        assert r.returncode == 0, r.stderr
    assert any((tmp_path / "numba-cache").rglob("*.nbi"))  # the first run compiled and cached
    assert runs[0].stdout == runs[1].stdout and len(runs[0].stdout.splitlines()) == 2
