"""Replay: the model (and, for comparison, the controller) over logged frames.

Sources: a flight recorded by this project (``flight.mcap``), a video file, or a folder of
images. For a recorded flight the configuration recorded with it is used unless another is
given; with the same configuration the replayed estimates must equal the logged ones bit for
bit (the model is deterministic and the log keeps the frames and their times exactly), and
the replay says whether they do. A flight whose recorder was killed is replayed as far as
its file could be recovered, and says so.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from avdm_common import cv
from avdm_common.camera import CameraGeometry
from avdm_common.configio import build
from avdm_common.errors import ConfigError
from avdm_uav.camera_sources import EndOfSource, SourceError, open_source
from avdm_uav.companion import FOLLOWER_RESET, Companion, CompanionConfig, calibrated_on_rise_of, vertical_limits_of
from avdm_uav.confidence import ConfidenceConfig
from avdm_uav.control import Command, ControlLaw, ControllerConfig, TerrainFollower
from avdm_uav.flightlog import FlightLog, read_flight
from avdm_uav.jsonsafe import finite_or_none
from avdm_uav.model import AVDMConfig, Estimate
from avdm_uav.telemetry import VehicleTelemetry

T = TypeVar("T", float, tuple[float, float])  # what an event's text is parsed into

FEED_AHEAD_S = 0.5  # the logged rates are fed this far ahead of each frame (the history keeps 2 s)


class StreamedFrames:
    """The frames of a video or an image folder, read one at a time each time they are
    iterated (the source is opened anew), so a long video or a folder of large images never
    sits in memory: ``(index, t_s, frame)``, resampled by area averaging by ``scale`` if it is
    not 1. ``shape`` is the (resampled) frames'; after an iteration, ``count`` is how many it
    gave and ``problem`` what stopped it early (a source that could only be read in part)."""

    def __init__(self, path: Path, frame_rate_hz: float | None, scale: float = 1.0) -> None:
        self.path, self.scale = path, scale
        self._requested_rate_hz = frame_rate_hz
        src = open_source(str(path), frame_rate_hz, paced=False)  # opening checks the first frame
        try:
            self.description = src.description
            self.frame_rate_hz = frame_rate_hz or src.frame_rate_hz
            assert src.shape is not None  # a video and a folder read their first frame when opened
            self.source_shape: tuple[int, int] = src.shape
        finally:
            src.close()
        self.count = 0
        self.problem: str | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return _scaled_shape(self.source_shape, self.scale)

    def with_scale(self, scale: float) -> StreamedFrames:
        out = StreamedFrames.__new__(StreamedFrames)
        out.__dict__.update(self.__dict__)
        out.scale = scale
        return out

    def __iter__(self) -> Iterator[tuple[int, float, np.ndarray]]:
        src = open_source(str(self.path), self._requested_rate_hz, paced=False)
        self.count, self.problem = 0, None
        size_wh = self.shape[::-1]
        try:
            while True:
                f = src.read(timeout_s=5.0)
                if f is None:
                    self.problem = f"{src.description}: no frame within 5 s; stopped there"
                    return
                frame = f.frame if self.scale == 1.0 else cv.resize_area(f.frame, size_wh)
                self.count += 1
                yield f.index, f.t_s, frame
        except EndOfSource:
            pass
        except SourceError as exc:
            self.problem = f"{exc} (replayed the {self.count} frames before it)"
        finally:
            src.close()


def _scaled_shape(shape: tuple[int, int], scale: float) -> tuple[int, int]:
    if abs(scale - 1.0) <= 1e-9:
        return shape
    return max(1, round(shape[0] * scale)), max(1, round(shape[1] * scale))


@dataclass
class ReplayFrames:
    """What a source gave: frames with their sequence numbers and times, and what was logged.

    A flight log's frames are a list (the log is read whole); a video's or a folder's are
    ``StreamedFrames``, read as they are replayed: their ``problem`` is known after that."""

    kind: str  # "mcap", "video", "folder"
    description: str
    frames: list[tuple[int, float, np.ndarray]] | StreamedFrames
    frame_rate_hz: float | None
    log: FlightLog | None = None
    problem: str | None = None  # a source that could only be read in part

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the frames."""
        if isinstance(self.frames, StreamedFrames):
            return self.frames.shape
        rows, cols = self.frames[0][2].shape
        return int(rows), int(cols)


@dataclass
class ReplayResult:
    source: ReplayFrames
    model: AVDMConfig
    detector: str
    estimates: list[tuple[int, float, Estimate]]
    comparison: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)


def _same(a: float | None, b: float) -> bool:
    if a is None:
        return not math.isfinite(b)
    return a == b


def load_frames(source: str | Path, frame_rate_hz: float | None = None, pixel_pitch_in_deg: float | None = None,
                pixel_pitch_out_deg: float | None = None) -> ReplayFrames:  # fmt: skip
    """The frames of an MCAP flight (read whole), a video or an image folder (read one at a
    time as they are replayed: ``StreamedFrames``; opening checks the first frame).

    ``pixel_pitch_in_deg`` (a video's degrees per pixel) with ``pixel_pitch_out_deg`` (the
    model's) resamples video and folder frames by area averaging to the model's pitch
    (``resampled``).
    """
    p = Path(source)
    if p.is_file() and p.suffix.lower() == ".mcap":
        log = read_flight(p)
        logged = [(f.seq, f.t_s, np.ascontiguousarray(f.frame)) for f in log.frames]
        if not logged:
            raise ConfigError(f"{p}: the flight log holds no camera frames" + (f" ({log.problem})" if log.problem else ""))
        rate = log.config.get("camera", {}).get("frame_rate_hz")
        return ReplayFrames("mcap", f"flight log {p}", logged, rate, log, log.problem if log.recovered else None)
    streamed = StreamedFrames(p, frame_rate_hz)
    kind = "folder" if p.is_dir() else "video"
    read = ReplayFrames(kind, streamed.description, streamed, streamed.frame_rate_hz)
    if pixel_pitch_in_deg is not None and pixel_pitch_out_deg is not None:
        return resampled(read, pixel_pitch_in_deg, pixel_pitch_out_deg)
    return read


def resampled(frames: ReplayFrames, pixel_pitch_in_deg: float, pixel_pitch_out_deg: float) -> ReplayFrames:
    """The frames resampled by area averaging from ``pixel_pitch_in_deg`` to the model's pitch."""
    scale = pixel_pitch_in_deg / pixel_pitch_out_deg
    if abs(scale - 1.0) <= 1e-9:
        return frames
    if isinstance(frames.frames, StreamedFrames):
        return replace(frames, frames=frames.frames.with_scale(frames.frames.scale * scale))
    out = []
    for index, t_s, img in frames.frames:
        h, w = img.shape
        out.append((index, t_s, cv.resize_area(img, (max(1, round(w * scale)), max(1, round(h * scale))))))
    return replace(frames, frames=out)


def controller_start_seq(log: FlightLog | None) -> int | None:
    """The frame at which the flight's controller took charge (its reset: the first frame
    whose logged command was the controller's, not the neutral setpoint); None for a video or
    a folder, where the controller runs from the first frame. A log with no active command
    (the vehicle was never the companion's) gives -1: nothing to replay for the controller."""
    if log is None:
        return None
    starts = [c["seq"] for c in log.commands if c.get("active")]
    if starts:
        return min(starts)
    if any("active" in c for c in log.commands):
        return -1
    resets = [e["t_s"] for e in log.events if e.get("text") == FOLLOWER_RESET]  # logs of format 1 carry no "active"
    if not resets:
        return -1
    return next((f.seq for f in log.frames if f.t_s >= resets[0]), -1)


class _Logged:
    """A logged MAVLink message (its fields as the flight log holds them), as the telemetry reads one."""

    def __init__(self, name: str, fields: dict[str, Any]) -> None:
        self._name = name
        self.__dict__.update({k: (math.nan if v is None else v) for k, v in fields.items()})

    def get_type(self) -> str:
        return self._name

    def __getattr__(self, name: str) -> Any:  # only for fields the log does not hold
        raise AttributeError(f"the logged {self._name} has no field {name!r}")


def _rate_messages(log: FlightLog | None) -> list[tuple[float, _Logged]]:
    """The logged messages that carry body rates, with their time on the vehicle's clock, in order."""
    if log is None:
        return []
    out = [(m["time_boot_ms"] / 1000.0, _Logged("ATTITUDE", m)) for m in log.mavlink.get("ATTITUDE", [])
           if m.get("time_boot_ms") is not None]  # fmt: skip
    out += [(m["time_usec"] / 1e6, _Logged("HIGHRES_IMU", m)) for m in log.mavlink.get("HIGHRES_IMU", [])
            if m.get("time_usec") is not None]  # fmt: skip
    return sorted(out, key=lambda p: p[0])


def replay(frames: ReplayFrames, model: AVDMConfig, detector: str, companion: CompanionConfig | None = None,
           camera: CameraGeometry | None = None, controller: ControllerConfig | None = None,
           confidence: ConfidenceConfig | None = None) -> ReplayResult:  # fmt: skip
    """The frames through the companion a flight flies with (``Companion``: the crop to the
    region of interest, the detector, rotation compensation from the logged body rates, the
    controller), the controller reset where the flight's took charge; ``controller`` defaults
    to the climb-rate law's defaults."""
    if camera is None:
        rows, cols = frames.shape
        camera = CameraGeometry(rows, cols, model.pixel_pitch_deg, model.frame_rate_hz)
    companion = companion if companion is not None else CompanionConfig(roi_rows=None)
    controller = controller if controller is not None else ControllerConfig()
    roi = companion.roi_shape(*camera.shape)
    telemetry = VehicleTelemetry()
    pipeline = Companion.build(model.with_camera(model.pixel_pitch_deg, model.frame_rate_hz, *roi),
                               replace(companion, detector=detector), controller, camera, telemetry,
                               confidence if confidence is not None else confidence_from_log(frames.log))  # fmt: skip
    rates = _rate_messages(frames.log)
    fed = 0
    start = controller_start_seq(frames.log)
    # the flight's own steadiness and speed, per frame (a log without the speed: not known, as it flew)
    steady_by_seq: dict[int, bool] = {}
    speed_by_seq: dict[int, float] = {}
    for c in frames.log.commands if frames.log else ():
        if c.get("steady") is not None:
            steady_by_seq[c["seq"]] = c["steady"]
        if c.get("speed_ratio") is not None:
            speed_by_seq[c["seq"]] = c["speed_ratio"]
    limits = _events_of(frames.log, vertical_limits_of)  # the autopilot's vertical limits (companion.vertical_limits_text)
    rises = _events_of(frames.log, calibrated_on_rise_of)  # calibrations on rising ground: omega_set
    offset_by_seq = (
        {e["seq"]: e["roi_row_offset"] for e in frames.log.estimates if e.get("roi_row_offset") is not None} if frames.log else {}
    )
    started = start is None
    estimates: list[tuple[int, float, Estimate]] = []
    commands: list[Command | None] = []
    for seq, t_s, frame in frames.frames:
        while fed < len(rates) and rates[fed][0] <= t_s + FEED_AHEAD_S:  # the rotation uses samples up to the exposure only
            telemetry.on_message(rates[fed][1], math.nan)
            fed += 1
        if not started and start is not None and 0 <= start <= seq:
            pipeline.follower.reset()  # as the flight's pilot did when the vehicle became the companion's
            started = True
        if seq in offset_by_seq:
            pipeline.recentre(int(offset_by_seq[seq]))  # where the flight put its region of interest
        while limits and limits[0][0] <= t_s:  # the autopilot's vertical limits, from the frame the flight took them
            pipeline.follower.limit_vertical(*limits.pop(0)[1])
        while rises and rises[0][0] < t_s:  # calibrated on rising ground after an earlier frame, as the flight was
            pipeline.follower.calibrate_on(*rises.pop(0))
        est, cmd = pipeline.on_frame(frame, t_s, steady_by_seq.get(seq, True), speed_by_seq.get(seq, math.nan))
        estimates.append((seq, t_s, est))
        commands.append(cmd if started else None)
    if isinstance(frames.frames, StreamedFrames):
        frames.problem = frames.frames.problem  # known now that the source has been read
    result = ReplayResult(frames, model, detector, estimates)
    result.controller = _controller_doc(result, pipeline.follower, controller, commands)
    return result


def compare_with_log(result: ReplayResult) -> dict[str, Any]:
    """Replayed against logged estimates, frame by frame."""
    log = result.source.log
    assert log is not None
    logged = {e["seq"]: e for e in log.estimates}
    matched = 0
    identical = True
    max_diff = 0.0
    both_valid = 0
    validity_differs = 0  # an estimate in one and none in the other
    first_diff: dict[str, Any] | None = None
    for seq, t_s, est in result.estimates:
        e = logged.get(seq)
        if e is None:
            continue
        matched += 1
        same = (
            _same(e["omega_deg_s"], est.omega_deg_s)
            and e["valid"] == est.valid
            and (e["reason"] or None) == (None if est.reason is None else str(est.reason))
            and ("confidence" not in e or _same(e["confidence"], est.confidence))  # logs before it was logged lack it
        )
        if e["omega_deg_s"] is not None and math.isfinite(est.omega_deg_s):
            max_diff = max(max_diff, abs(e["omega_deg_s"] - est.omega_deg_s))
            both_valid += 1
        elif (e["omega_deg_s"] is None) != (not math.isfinite(est.omega_deg_s)):
            validity_differs += 1
        if not same and identical:
            identical = False
            first_diff = {"seq": seq, "t_s": t_s, "logged": e["omega_deg_s"], "replayed": finite_or_none(est.omega_deg_s),
                          "logged_reason": e["reason"], "replayed_reason": None if est.reason is None else str(est.reason)}  # fmt: skip
    seqs = [f[0] for f in result.source.frames]
    missing = sum(max(0, b - a - 1) for a, b in itertools.pairwise(seqs))  # frames a damaged log lost
    return {"identical": identical and matched > 0, "compared": matched, "logged": len(logged), "both_valid": both_valid,
            "missing_frames": missing,
            "max_abs_diff_deg_s": max_diff, "validity_differs": validity_differs, "first_difference": first_diff}  # fmt: skip


def _events_of(log: FlightLog | None, parse: Callable[[str], T | None]) -> list[tuple[float, T]]:
    """(time, value) of each of the flight's events whose text ``parse`` reads, in time order."""
    found = [(e["t_s"], parse(e.get("text") or "")) for e in (log.events if log is not None else [])]
    return sorted((t, v) for t, v in found if v is not None and isinstance(t, float) and math.isfinite(t))


def _controller_doc(result: ReplayResult, follower: TerrainFollower, controller: ControllerConfig,
                    commands: list[Command | None]) -> dict[str, Any]:  # fmt: skip
    """The replayed commands, compared with the logged ones where there are some."""
    log = result.source.log
    logged = {c["seq"]: c for c in (log.commands if log is not None else [])}
    field_name = "climb_rate_m_s" if controller.law is ControlLaw.CLIMB_RATE else "thrust_norm"
    values: list[float] = []
    compared = 0
    identical = True
    max_diff = 0.0
    for (seq, _, _), cmd in zip(result.estimates, commands, strict=True):
        v = math.nan if cmd is None else getattr(cmd, field_name)
        values.append(v)
        c = logged.get(seq)
        if cmd is None or c is None or c.get("phase") is None or c.get("active") is False:
            continue
        compared += 1
        if not _same(c[field_name], v):
            identical = False
            if c[field_name] is not None and math.isfinite(v):
                max_diff = max(max_diff, abs(c[field_name] - v))
    return {
        "law": str(controller.law),
        "omega_set_deg_s": finite_or_none(follower.omega_set_deg_s),
        "calibrated_at_s": finite_or_none(follower.calibrated_at_s),
        "compared": compared,
        "identical": identical if log is not None and compared > 0 else None,  # None: nothing to compare
        "max_abs_diff": max_diff,
        "field": field_name,
        "values": values,
    }


def confidence_from_log(log: FlightLog | None) -> ConfidenceConfig:
    """The texture confidence a flight flew with (the defaults for a log from before it was logged)."""
    doc = log.config.get("confidence") if log is not None else None
    return build(ConfidenceConfig, doc) if isinstance(doc, dict) else ConfidenceConfig()


def model_from_log(log: FlightLog) -> tuple[AVDMConfig, CompanionConfig, ControllerConfig, CameraGeometry]:
    """The model, ROI, controller and camera a flight was flown with."""
    c = log.config
    try:
        model = build(AVDMConfig, c["model"])
        companion = build(CompanionConfig, c["companion"])
        controller = build(ControllerConfig, c["controller"])
        camera = build(CameraGeometry, c["camera"])
    except KeyError as exc:
        raise ConfigError(f"{log.path}: the flight log's configuration has no {exc.args[0]!r}; pass --config") from None
    return model, companion, controller, camera
