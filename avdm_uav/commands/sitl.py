"""``avdm-uav sitl``: one terrain-following flight in the simulator, with its outputs."""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from avdm_common.configio import to_mapping
from avdm_uav import plots
from avdm_uav.jsonsafe import json_safe
from avdm_uav.progress import Progress


def write_trace_csv(path: Path, trace: dict[str, np.ndarray], reasons: list[str | None]) -> None:
    from sim_bridge.lockstep import PHASE_CODES

    phases = {code: str(p) for p, code in PHASE_CODES.items()}
    names = list(trace)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*names, "reason"])
        cols = [trace[k] for k in names]
        for i in range(len(cols[0])):
            row: list[Any] = []
            for name, col in zip(names, cols, strict=True):
                v = col[i]
                if name == "phase":
                    row.append(phases.get(int(v), "") if math.isfinite(v) else "")
                elif name in ("valid", "sent"):
                    row.append(int(v) if math.isfinite(v) else "")
                else:
                    row.append("" if not math.isfinite(v) else f"{v:.9g}")
            row.append(reasons[i] or "")
            w.writerow(row)


def open_recording(scenario: Any, out: Path, detector: str | None) -> Any:
    """The SITL flight's recording in ``out`` (a previous run's there is replaced)."""
    import dataclasses

    from avdm_uav.flightlog import FlightLogError
    from avdm_uav.recording import FlightRecording, attachments_for, camera_doc, flight_config

    try:
        _remove_previous_recording(out)
    except OSError as exc:
        raise FlightLogError(f"cannot record the flight in {out}: {exc.strerror or exc}") from None
    c = scenario.config
    companion = c.companion if detector is None or detector == "oracle" else dataclasses.replace(c.companion, detector=detector)
    cam = c.camera
    doc = flight_config(scenario.model, companion, c.controller, camera_doc(cam.rows, cam.cols, cam.effective_pixel_pitch_deg, cam.frame_rate_hz),
                        {"scenario": to_mapping(c), "mode": "lockstep", "detector": detector or c.companion.detector})  # fmt: skip
    model_path = c.model if c.model.is_absolute() else scenario.base_dir / c.model
    return FlightRecording(out, doc, attachments_for(scenario.path, model_path))


def run(
    scenario_path: Path,
    out: Path,
    duration_s: float | None = None,
    seed: int | None = None,
    detector: str | None = None,
    quiet: bool = False,
) -> dict[str, Any]:
    from sim_bridge.lockstep import run_lockstep
    from sim_bridge.scenario import load_scenario
    from sim_bridge.summary import one_paragraph, summarise

    scenario = load_scenario(scenario_path, seed=seed, duration_s=duration_s)
    recording = open_recording(scenario, out, detector)
    bar = Progress(f"sitl {scenario.config.name}", stream=None if quiet else sys.stderr)
    try:
        result = run_lockstep(scenario, detector, progress=bar.update, recording=recording)
    finally:
        bar.close()
        rec = recording.close()
    summary = summarise(result)
    summary["recording"] = rec
    (out / "summary.json").write_text(json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")
    write_trace_csv(out / "trace.csv", result.trace, result.reasons)
    title = f"{scenario.config.name}, seed {scenario.config.seed}, {result.detector}: " + (
        "crashed" if summary["crashed"] else f"following ratio {summary['following_ratio']:.3f}"
    )
    plots.flight_figure(result.trace, out / "flight.png", title, result.calibrated_at_s, result.omega_set_deg_s)
    if not quiet:
        print(one_paragraph(summary))
        print(
            f"wrote {out / 'summary.json'}, {out / 'trace.csv'}, {out / 'flight.png'}, {out / 'flight.mcap'} and {out / 'flight.tlog'}"
        )
        if rec.get("error"):
            print(f"the flight log is incomplete: {rec['error']}")
    return summary


def _remove_previous_recording(d: Path) -> None:
    """A previous run's flight log in ``d`` goes: a recorder never overwrites one."""
    from avdm_uav.recording import MCAP_NAME, TLOG_NAME

    d.mkdir(parents=True, exist_ok=True)
    for name in (MCAP_NAME, TLOG_NAME):
        (d / name).unlink(missing_ok=True)


def _free_port(kind: int) -> int:
    import socket

    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _read_companion_trace(path: Path) -> dict[str, list[str]]:
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    return {k: [r[k] for r in rows] for k in (rows[0].keys() if rows else [])}


def _f(v: str) -> float:
    return float(v) if v not in ("", None) else math.nan


def _realtime_aborted(fly: dict[str, Any]) -> str | None:
    """Why the companion never flew the vehicle, if it did not (leaving at the end is fine)."""
    if fly["link_state"] == "failed":
        return f"companion link failed: {fly['link_reason']}"
    if fly["offboard_at_s"] is None:
        return f"the companion never had the vehicle in offboard ({fly['end']})"
    return None


def run_realtime(
    scenario_path: Path,
    out: Path,
    duration_s: float | None = None,
    seed: int | None = None,
    backend: str = "pymavlink",
    autopilot: str = "px4",
    speed: float = 1.0,
    quiet: bool = False,
) -> dict[str, Any]:
    """The same flight as two processes: ``avdm-sim serve`` and ``avdm-uav fly`` over loopback."""
    import socket
    import subprocess
    import time as _time

    from avdm_uav.control import Phase
    from avdm_uav.recording import MCAP_NAME, TLOG_NAME
    from sim_bridge.lockstep import PHASE_CODES, TRACE_COLUMNS, FlightResult
    from sim_bridge.scenario import load_scenario
    from sim_bridge.serve import load_truth
    from sim_bridge.summary import one_paragraph, summarise

    scenario = load_scenario(scenario_path, seed=seed, duration_s=duration_s)
    duration = scenario.config.duration_s
    for d in (out, out / "companion"):  # fly refuses to overwrite a recording
        _remove_previous_recording(d)
    udp = _free_port(socket.SOCK_DGRAM)
    tcp = _free_port(socket.SOCK_STREAM)
    frames_addr = f"tcp://127.0.0.1:{tcp}"
    connect = f"udpin://127.0.0.1:{udp}" if backend == "mavsdk" else f"udpin:127.0.0.1:{udp}"
    py = sys.executable
    fly_cmd = [py, "-m", "avdm_uav.cli", "fly", "--connect", connect, "--camera", frames_addr, "--config", str(scenario.path),
               "--backend", backend, "--out", str(out / "companion"), "--duration", str(duration / speed + 30.0)]  # fmt: skip
    sim_cmd = [py, "-m", "sim_bridge.cli", "serve", str(scenario.path), "--mavlink", f"udpout:127.0.0.1:{udp}", "--frames",
               frames_addr, "--autopilot", autopilot, "--speed", str(speed), "--duration", str(duration),
               "--seed", str(scenario.config.seed), "--out", str(out / "sim"), "--wait-for-companion", "20"]  # fmt: skip
    t0 = _time.perf_counter()
    logs = {n: (out / f"{n}.log").open("w") for n in ("companion", "sim")}
    fly = subprocess.Popen(fly_cmd, stdout=logs["companion"], stderr=subprocess.STDOUT)
    sim = subprocess.Popen(sim_cmd, stdout=logs["sim"], stderr=subprocess.STDOUT)
    bar = Progress(f"sitl --realtime {scenario.config.name}", stream=None if quiet else sys.stderr)
    try:
        while sim.poll() is None:
            bar.update(min(_time.perf_counter() - t0, duration / speed), duration / speed)
            _time.sleep(0.2)
        fly.wait(timeout=30)
    except BaseException:
        for p in (sim, fly):
            if p.poll() is None:
                p.terminate()
        raise
    finally:
        for fh in logs.values():
            fh.close()
        bar.close()
    wall = _time.perf_counter() - t0
    truth_path = out / "sim" / "truth.npz"
    comp_path = out / "companion" / "fly_trace.csv"
    if not truth_path.is_file() or not comp_path.is_file():
        raise RuntimeError(f"the realtime run failed: see {out / 'sim.log'} and {out / 'companion.log'}")
    truth = load_truth(truth_path)
    comp = _read_companion_trace(comp_path)
    fly_summary = json.loads((out / "companion" / "fly_summary.json").read_text())
    sim_summary = json.loads((out / "sim" / "serve_summary.json").read_text())
    by_seq = {int(float(s)): i for i, s in enumerate(comp.get("seq", [])) if s not in ("", None)}
    n = len(truth["seq"])
    trace = {c: np.full(n, np.nan) for c in TRACE_COLUMNS}
    for c in ("t_s", "x_m", "altitude_m", "terrain_m", "agl_m", "vz_up_m_s", "vx_m_s", "omega_true_deg_s", "lift_n"):
        trace[c][:] = truth[c][:n]  # the simulator's side, frame by frame
    phase_codes = {str(p): code for p, code in PHASE_CODES.items()}
    reasons: list[str | None] = []
    processed = 0
    for k in range(n):
        i = by_seq.get(int(truth["seq"][k]))
        if i is None:
            trace["valid"][k] = 0.0
            trace["sent"][k] = 0.0
            reasons.append("frame-not-processed")
            continue
        trace["omega_est_deg_s"][k] = _f(comp["omega_est_deg_s"][i])
        trace["omega_used_deg_s"][k] = _f(comp["omega_used_deg_s"][i])
        trace["valid"][k] = _f(comp["valid"][i])
        trace["climb_sp_m_s"][k] = _f(comp["climb_sp_m_s"][i])
        trace["thrust_sp"][k] = _f(comp["thrust_sp"][i])
        trace["sent"][k] = _f(comp["sent"][i])
        phase = comp["phase"][i]  # "waiting" (before OFFBOARD) counts as calibrating: level flight
        trace["phase"][k] = phase_codes.get(phase, PHASE_CODES[Phase.CALIBRATING])
        reasons.append(None if trace["valid"][k] else "invalid")
        processed += 1
    result = FlightResult(
        scenario=scenario,
        detector=scenario.config.companion.detector,
        trace=trace,
        reasons=reasons,
        crashed=bool(sim_summary["crashed"]),
        frames=n,
        setpoints=int(fly_summary["setpoints"]),
        omega_set_deg_s=float(fly_summary["omega_set_deg_s"] if fly_summary["omega_set_deg_s"] is not None else math.nan),
        calibrated_at_s=float(fly_summary["calibrated_at_s"] if fly_summary["calibrated_at_s"] is not None else math.nan),
        wall_s=wall,
        aborted=_realtime_aborted(fly_summary),
        extra={
            "frames_processed": processed,
            "frames_dropped": n - processed,
            "latency_median_ms": fly_summary["latency_median_ms"],
            "latency_p99_ms": fly_summary["latency_p99_ms"],
            "setpoints_applied": sim_summary["setpoints_applied"],
            "late_frames": sim_summary["late_frames"],
        },
    )
    summary = summarise(result)
    summary.update({"mode": "realtime", "backend": backend, "autopilot": autopilot, "speed": speed})
    rec = dict(fly_summary.get("recording") or {})
    for key, name in (("mcap", MCAP_NAME), ("tlog", TLOG_NAME)):  # the companion's recording, where lockstep puts its own
        src = out / "companion" / name
        if src.is_file():
            src.replace(out / name)
            rec[key] = str(out / name)
    summary["recording"] = rec
    (out / "summary.json").write_text(json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")
    write_trace_csv(out / "trace.csv", trace, reasons)
    title = f"{scenario.config.name} (real time, {backend}, {autopilot}), seed {scenario.config.seed}: " + (
        "crashed" if summary["crashed"] else f"following ratio {summary['following_ratio']:.3f}"
    )
    plots.flight_figure(trace, out / "flight.png", title, result.calibrated_at_s, result.omega_set_deg_s)
    if not quiet:
        print(one_paragraph(summary))
        print(f"frames dropped {summary['frames_dropped']}; companion latency median {summary['latency_median_ms']:.2f} ms, "
              f"p99 {summary['latency_p99_ms']:.2f} ms; wrote {out} (the companion's recording: flight.mcap, flight.tlog)")  # fmt: skip
    return summary
