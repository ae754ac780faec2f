"""The simulated camera's faults (``faults:``): what each does to the frames, and bad entries."""

from __future__ import annotations

import math

import numpy as np
import pytest

from avdm_common.configio import build
from avdm_common.errors import ConfigError
from sim_bridge.scenario import CameraFault, FaultKind, ScenarioConfig, load_scenario
from sim_bridge.simvehicle import FAULT_BITS, CameraFaults, fault_names
from tests.conftest import CONFIGS

RATE_HZ = 200.0
SHAPE = (66, 60)


def _take(faults: tuple[CameraFault, ...], seconds: float, offset_s: float = 100.0) -> list:
    """Frames 0 .. of ``seconds`` through the faults: (index, t, taken), pixels unique per frame."""
    cam = CameraFaults(faults, SHAPE)
    out = []
    for k in range(round(seconds * RATE_HZ)):
        t = (k + 1) / RATE_HZ
        frame = np.full(SHAPE, k % 256, np.uint8)
        out.append((k, t, cam.take(k, t, offset_s + t, frame)))
    return out


def test_that_a_healthy_camera_hands_over_every_frame_as_taken() -> None:
    for k, t, f in _take((), 1.0):
        assert f.deliver and f.camera_seq == k and f.stamp_s == 100.0 + t and f.fault == 0 and f.frame[0, 0] == k % 256


def test_that_a_stall_withholds_every_frame_from_its_start_for_its_duration() -> None:
    frames = _take((CameraFault(FaultKind.STALL, 0.5, for_s=0.25),), 1.0)
    withheld = [t for _k, t, f in frames if not f.deliver]
    assert withheld[0] == pytest.approx(0.5) and withheld[-1] == pytest.approx(0.745) and len(withheld) == 50
    assert all(fault_names(f.fault) == ["stall"] for _k, _t, f in frames if not f.deliver)
    forever = _take((CameraFault(FaultKind.STALL, 0.5),), 1.0)
    assert sum(not f.deliver for _k, _t, f in forever) == 101  # 0.5 ... 1.0 s


def test_that_one_frame_faults_hit_exactly_one_frame_handed_over() -> None:
    faults = (
        CameraFault(FaultKind.STALL, 0.2, for_s=0.1),
        CameraFault(FaultKind.NAN_STAMP, 0.25),  # inside the stall: the first frame after it
        CameraFault(FaultKind.STAMP_AHEAD, 0.5, by_s=1000.0),
        CameraFault(FaultKind.WRONG_SHAPE, 0.6),
    )
    frames = {round(t, 3): f for _k, t, f in _take(faults, 1.0)}
    assert math.isnan(frames[0.3].stamp_s) and frames[0.3].fault == FAULT_BITS[FaultKind.NAN_STAMP]
    assert sum(math.isnan(f.stamp_s) for f in frames.values()) == 1
    assert frames[0.5].stamp_s == pytest.approx(1100.5) and frames[0.505].stamp_s == pytest.approx(100.505)
    assert frames[0.6].frame.shape == (33, 30) and frames[0.605].frame.shape == SHAPE
    assert sum(f.fault != 0 and f.deliver for f in frames.values()) == 3


def test_that_a_clock_step_shifts_every_later_stamp_and_a_restart_starts_clock_and_numbers_at_zero() -> None:
    faults = (CameraFault(FaultKind.CLOCK_STEP, 0.3, by_s=-30.0), CameraFault(FaultKind.RESTART, 0.6),
              CameraFault(FaultKind.CLOCK_STEP, 0.8, by_s=2.0))  # fmt: skip
    frames = {round(t, 3): (k, f) for k, t, f in _take(faults, 1.0)}
    assert frames[0.295][1].stamp_s == pytest.approx(100.295)
    assert frames[0.3][1].stamp_s == pytest.approx(70.3) and frames[0.595][1].stamp_s == pytest.approx(70.595)
    assert fault_names(frames[0.3][1].fault) == ["clock-step"] and frames[0.305][1].fault == 0
    k0, first = frames[0.6]
    assert first.stamp_s == pytest.approx(0.0) and first.camera_seq == 0 and fault_names(first.fault) == ["restart"]
    k, later = frames[0.7]
    assert later.camera_seq == k - k0 and later.stamp_s == pytest.approx(0.1)  # the old step went with the old clock
    assert frames[0.8][1].stamp_s == pytest.approx(2.2)


def test_that_a_frozen_sensor_repeats_the_last_pixels_with_new_stamps() -> None:
    frames = _take((CameraFault(FaultKind.FREEZE, 0.5, for_s=0.1),), 1.0)
    frozen = [(t, f) for _k, t, f in frames if f.fault]
    assert len(frozen) == 20
    before = frames[98][2]  # exposed at 0.495 s, the last frame before the freeze
    assert all(np.array_equal(f.frame, before.frame) for _t, f in frozen)
    assert len({f.stamp_s for _t, f in frozen}) == 20 and all(f.deliver for _t, f in frozen)
    assert frames[120][2].frame[0, 0] == 120  # live again after it


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ({"kind": "hiccup", "at_s": 1.0}, "faults[0].kind: must be one of"),
        ({"kind": "stall", "at_s": -1.0}, "faults[0].at_s: must be a time >= 0 s"),
        ({"kind": "stall", "at_s": 1.0, "for_s": 0.0}, "faults[0].for_s"),
        ({"kind": "nan-stamp", "at_s": 1.0, "for_s": 1.0}, "faults[0].for_s"),
        ({"kind": "clock-step", "at_s": 1.0}, "faults[0].by_s: is needed"),
        ({"kind": "stamp-ahead", "at_s": 1.0, "by_s": -5.0}, "faults[0].by_s: must be > 0"),
        ({"kind": "stamp-ahead", "at_s": 1.0, "by_s": 1e9}, "faults[0].by_s: must be a non-zero number"),
        ({"kind": "restart", "at_s": 1.0, "rows": 10}, "faults[0].rows"),
        ({"kind": "wrong-shape", "at_s": 1.0, "rows": 66, "cols": 60}, "faults[0]: a wrong-shape frame of 66 x 60"),
        ({"kind": "stall", "at_s": 1.0, "when": 2}, "faults[0].when: unknown key"),
    ],
)
def test_that_a_bad_fault_is_one_line_naming_the_key(entry: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=r"^" + message.replace("[", r"\[").replace("]", r"\]").replace(".", r"\.")):
        build(ScenarioConfig, {"faults": [entry]})


def test_that_the_shipped_fault_scenarios_load_with_their_faults() -> None:
    kinds = set()
    for path in sorted((CONFIGS / "scenarios").glob("faults_*.yaml")):
        kinds |= {f.kind for f in load_scenario(path).config.faults}
    assert kinds == set(FaultKind)


def test_that_a_drop_loses_one_frame_in_every_from_its_start_and_skips_its_number() -> None:
    frames = _take((CameraFault(FaultKind.DROP, 0.5, for_s=0.5, every=10),), 1.2)
    lost = [(k, t) for k, t, f in frames if not f.deliver]
    assert [k for k, _t in lost] == list(range(99, 199, 10))  # the frame at 0.5 s and every 10th after, until 1.0 s
    assert all(fault_names(f.fault) == ["drop"] for _k, _t, f in frames if not f.deliver)
    kept = [f for _k, _t, f in frames if f.deliver]
    assert [f.camera_seq for f in kept] == [k for k, _t, f in frames if f.deliver]  # the numbers go on: a gap, not a restart
    with pytest.raises(ConfigError, match="every"):
        CameraFault(FaultKind.DROP, 0.5)
    with pytest.raises(ConfigError, match="every"):
        CameraFault(FaultKind.STALL, 0.5, every=10)
    with pytest.raises(ConfigError, match="every"):
        CameraFault(FaultKind.DROP, 0.5, every=1)
