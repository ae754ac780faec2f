"""``avdm-uav replay``: the model and the controller over a recorded flight, a video or images."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from avdm_common.camera import CameraGeometry
from avdm_common.errors import ConfigError
from avdm_uav import plots
from avdm_uav.camera_sources import MAX_IMAGE_PIXELS
from avdm_uav.companion import CompanionConfig
from avdm_uav.control import ControllerConfig
from avdm_uav.jsonsafe import json_safe
from avdm_uav.model import AVDMConfig, DecoderKind
from avdm_uav.paths import DEFAULT_AVDM_CONFIG, shipped
from avdm_uav.replay import compare_with_log, load_frames, model_from_log, replay, resampled

MIN_ROWS = 8  # the model's fewest rows along the motion axis


def run(
    source: Path,
    out: Path,
    config: Path | None = None,
    detector: str | None = None,
    rate_hz: float | None = None,
    pixel_pitch_deg: float | None = None,
    fov_deg: float | None = None,
    roi_rows: int | None = None,
    quiet: bool = False,
) -> dict[str, Any]:
    if not source.exists():
        raise ConfigError(f"{source}: no such file or folder")
    out.mkdir(parents=True, exist_ok=True)  # an output that cannot be written fails here, before the work
    is_log = source.is_file() and source.suffix.lower() == ".mcap"
    if is_log:
        frames = load_frames(source)
        assert frames.log is not None
        model, companion, controller, camera = model_from_log(frames.log)
        if config is not None:  # another model on the same flight
            flown = model
            model = AVDMConfig.from_yaml(config).with_camera(flown.pixel_pitch_deg, flown.frame_rate_hz, flown.rows, flown.cols)
        if roi_rows is not None:
            companion = CompanionConfig(companion.detector, roi_rows, companion.roi_cols)
        detector = detector or _detector_for(model, companion.detector, config is not None)
    else:
        base = AVDMConfig.from_yaml(config if config is not None else shipped(DEFAULT_AVDM_CONFIG))
        want_pitch = base.decoder.fitted_pixel_pitch_deg or base.pixel_pitch_deg
        probe = load_frames(source, rate_hz)  # opened for the frame size and rate; read frame by frame in replay
        rows0 = probe.shape[0]
        pitch_in = pixel_pitch_deg if pixel_pitch_deg is not None else (fov_deg / rows0 if fov_deg is not None else None)
        if pitch_in is not None and not math.isclose(pitch_in, want_pitch, rel_tol=1e-6):
            option = "--pixel-pitch-deg" if pixel_pitch_deg is not None else "--fov-deg"
            _check_resampled(source, probe.shape, pitch_in / want_pitch, option)
            frames = resampled(probe, pitch_in, want_pitch)  # to the model's pitch
        else:
            frames = probe
        rate = rate_hz or frames.frame_rate_hz
        if not rate:
            raise ConfigError(f"{source}: the frame rate is unknown; pass --rate")
        rows, cols = frames.shape
        pitch = want_pitch if pitch_in is not None else base.pixel_pitch_deg
        try:
            model = base.with_camera(pitch, float(rate), rows, cols)
        except ConfigError as exc:
            raise ConfigError(
                f"{source}: {rate:g} frames/s does not suit this model config ({exc}); fit a decoder for the rate with "
                f"`avdm-uav fit --frame-rate-hz {rate:g} --tau-s {1.0 / float(rate):.6g} --no-peers --out configs/avdm_{rate:g}hz.yaml` "
                f"and pass it with --config"
            ) from None
        if base.decoder.fitted_frame_rate_hz is not None and not math.isclose(
            base.decoder.fitted_frame_rate_hz, rate, rel_tol=1e-6
        ):
            print(f"warning: the decoder was fitted at {base.decoder.fitted_frame_rate_hz:g} frames/s, the source runs at {rate:g}; "
                  "its estimates are not calibrated (fit one for this rate: see docs/LOGS.md)", file=sys.stderr)  # fmt: skip
        companion = CompanionConfig(detector or _detector_for(base, "avdm-cal", True), roi_rows, None)
        controller = ControllerConfig()
        camera = CameraGeometry(rows, cols, pitch, float(rate))
        detector = companion.detector
    result = replay(frames, model, detector, companion, camera, controller)
    if is_log:
        result.comparison = compare_with_log(result)
    doc = _document(result, source, config)
    (out / "replay.json").write_text(json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n")
    t = np.array([t for _, t, _ in result.estimates])
    replayed = np.array([e.omega_deg_s for _, _, e in result.estimates])
    logged: np.ndarray | None = None
    if frames.log is not None:
        by_seq = {e["seq"]: e["omega_deg_s"] for e in frames.log.estimates}
        logged = np.array([np.nan if by_seq.get(s) is None else by_seq[s] for s, _, _ in result.estimates])
    cmd = {result.controller["field"]: np.array(result.controller["values"], dtype=float)}
    title = f"replay of {source.name} ({detector})"
    if result.comparison:
        title += (
            ": identical to the log"
            if result.comparison["identical"]
            else f": differs (max {result.comparison['max_abs_diff_deg_s']:.3g} deg/s)"
        )
    plots.replay_figure(t, replayed, out / "replay.png", title, logged, result.controller["omega_set_deg_s"], cmd)
    if not quiet:
        print(summary_text(doc))
        if frames.problem:
            print(f"warning: {frames.problem}", file=sys.stderr)
    return doc


def _check_resampled(source: Path, shape: tuple[int, int], scale: float, option: str) -> None:
    """The frames resampled to the model's pitch must still be a frame the model can take."""
    rows, cols = max(1, round(shape[0] * scale)), max(1, round(shape[1] * scale))
    if rows < MIN_ROWS or rows * cols > MAX_IMAGE_PIXELS:
        raise ConfigError(
            f"{option}: {source}'s {shape[0]} x {shape[1]} pixels at the model's pitch would be {rows} x {cols} "
            f"(at least {MIN_ROWS} rows and at most {MAX_IMAGE_PIXELS / 1e6:.0f} Mpx); check the value"
        )


def _document(result: Any, source: Path, config: Path | None) -> dict[str, Any]:
    est = [e for _, _, e in result.estimates]
    omegas = np.array([e.omega_deg_s for e in est])
    ok = np.isfinite(omegas)
    reasons: dict[str, int] = {}
    for e in est:
        if e.reason is not None:
            reasons[str(e.reason)] = reasons.get(str(e.reason), 0) + 1
    summary = {
        "frames": len(est),
        "valid_fraction": float(ok.mean()) if est else 0.0,
        "omega_median_deg_s": float(np.median(omegas[ok])) if ok.any() else None,
        "omega_p10_deg_s": float(np.percentile(omegas[ok], 10)) if ok.any() else None,
        "omega_p90_deg_s": float(np.percentile(omegas[ok], 90)) if ok.any() else None,
        "invalid_reasons": reasons,
    }
    if result.comparison:
        summary["identical"] = result.comparison["identical"]
        summary["max_abs_diff_deg_s"] = result.comparison["max_abs_diff_deg_s"]
    ctrl = {k: v for k, v in result.controller.items() if k != "values"}
    return {
        "source": str(source),
        "kind": result.source.kind,
        "description": result.source.description,
        "recovered": bool(result.source.log is not None and result.source.log.recovered),
        "problem": result.source.problem,
        "config": str(config)
        if config is not None
        else ("the flight's own" if result.source.log is not None else "configs/avdm.yaml"),
        "detector": result.detector,
        "model": _model_doc(result.model),
        "summary": summary,
        "comparison": result.comparison,
        "controller": ctrl,
        "estimates": _estimates_doc(result),
    }


def _estimates_doc(result: Any) -> list[dict[str, Any]]:
    """Per frame: the replayed estimate, the controller's output on it, and (for a flight log)
    what the flight logged for that frame."""
    logged = {e["seq"]: e for e in result.source.log.estimates} if result.source.log is not None else None
    values = result.controller.get("values") or [math.nan] * len(result.estimates)
    field = result.controller.get("field", "command")
    out = []
    for (seq, t_s, e), v in zip(result.estimates, values, strict=True):
        d = _estimate_doc(seq, t_s, e)
        d[field] = v
        if logged is not None:
            le = logged.get(seq)
            d["logged_omega_deg_s"] = None if le is None else le["omega_deg_s"]
            d["logged_valid"] = None if le is None else le["valid"]
        out.append(d)
    return out


def _detector_for(model: AVDMConfig, default: str, config_given: bool) -> str:
    """The AVDM detector that decodes with the given config's decoder (``avdm`` for the
    paper's eq 9, ``avdm-cal`` for the calibrated one); a peer detector stays as it is."""
    if not config_given or default not in ("avdm", "avdm-cal"):
        return default
    return "avdm" if model.decoder.kind is DecoderKind.PAPER else "avdm-cal"


def _model_doc(m: Any) -> dict[str, Any]:
    return {"rows": m.rows, "cols": m.cols, "pixel_pitch_deg": m.pixel_pitch_deg, "frame_rate_hz": m.frame_rate_hz,
            "decoder": str(m.decoder.kind)}  # fmt: skip


def _estimate_doc(seq: int, t_s: float, e: Any) -> dict[str, Any]:
    return {"seq": seq, "t_s": t_s, "omega_deg_s": e.omega_deg_s, "valid": e.valid, "reason": None if e.reason is None else str(e.reason),
            "contrast": e.contrast, "period_deg": e.period_deg, "response": e.response}  # fmt: skip


def summary_text(doc: dict[str, Any]) -> str:
    s = doc["summary"]
    med = "n/a" if s["omega_median_deg_s"] is None else f"{s['omega_median_deg_s']:.1f} deg/s"
    text = f"replay of {doc['description']} with {doc['detector']}: {s['frames']} frames, {100 * s['valid_fraction']:.1f}% valid, median omega {med}"
    if doc["comparison"]:
        c = doc["comparison"]
        text += (f"; {'IDENTICAL to' if c['identical'] else 'DIFFERENT from'} the logged estimates "
                 f"({c['compared']} compared, largest difference {c['max_abs_diff_deg_s']:.3g} deg/s over the "
                 f"{c['both_valid']} valid in both, {c['validity_differs']} valid in only one)")  # fmt: skip
        if c["missing_frames"]:
            text += f"; the log lacks {c['missing_frames']} frames, so the model's state differs after the gap"
        ctrl = doc["controller"]
        if ctrl.get("identical") is not None:
            text += f"; controller {'identical' if ctrl['identical'] else 'different'} ({ctrl['compared']} commands)"
        else:
            text += "; no logged commands to compare the controller with"
    if doc["recovered"]:
        text += f"; read from a damaged or unfinished log: {doc['problem']}"
    return text + "."
