"""``avdm-uav sitl``: one terrain-following flight in the simulator, with its outputs.

Lockstep by default (``simflight.fly_lockstep``), or as two real-time processes
(``--realtime``: ``simflight.fly_realtime``); both write the same outputs from the same
joined trace: ``summary.json``, ``trace.csv``, ``flight.png``, ``flight.mcap`` and
``flight.tlog``.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from avdm_common.configio import to_mapping
from avdm_uav import plots
from avdm_uav.commands.simflight import ORACLE, SitlFlight, fly_lockstep, fly_realtime, load_flight
from avdm_uav.flightlog import FlightLogError
from avdm_uav.jsonsafe import json_safe
from avdm_uav.progress import Progress
from avdm_uav.recording import MCAP_NAME, TLOG_NAME, FlightRecording, attachments_for, camera_doc, flight_config
from avdm_uav.tracefile import write_csv
from sim_bridge.summary import FlightResult, one_paragraph, summarise


def open_recording(flight: SitlFlight, out: Path) -> Callable[[Callable[[], float]], FlightRecording]:
    """The lockstep flight's recording in ``out`` (a previous run's there is replaced),
    opened once the flight gives its clock; problems with ``out`` are reported here."""
    try:
        _remove_previous_recording(out)
    except OSError as exc:
        raise FlightLogError(f"cannot record the flight in {out}: {exc.strerror or exc}") from None
    loaded = flight.settings
    s = loaded.settings
    cam = s.camera
    doc = flight_config(loaded.model, s.companion, s.controller, camera_doc(cam),
                        {"scenario": to_mapping(flight.scenario.config), "mode": "lockstep", "detector": flight.detector,
                         "confidence": to_mapping(s.confidence), "supervisor": to_mapping(s.supervisor)})  # fmt: skip
    attachments = attachments_for(flight.scenario.path, loaded.model_path)

    def opener(clock_s: Callable[[], float]) -> FlightRecording:
        return FlightRecording(out, doc, attachments, clock_s=clock_s)

    return opener


def write_outputs(result: FlightResult, out: Path, summary: dict[str, Any], title: str) -> None:
    (out / "summary.json").write_text(json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n")
    write_csv(out / "trace.csv", result.trace)
    fate = "CRASHED" if summary["crashed"] else f"following ratio {summary['following_ratio']:.3f}"
    if summary.get("flew_away"):
        fate = "FLEW AWAY, " + fate
    plots.flight_figure(result.trace, out / "flight.png", f"{title}: {fate}", result.calibrated_at_s, result.omega_set_deg_s,
                        crashed=bool(summary["crashed"]), flew_away=bool(summary.get("flew_away", False)),
                        handed_back=summary.get("handed_back"), handed_back_at_s=summary.get("handed_back_at_s", math.nan))  # fmt: skip


def run(
    scenario_path: Path,
    out: Path,
    duration_s: float | None = None,
    seed: int | None = None,
    detector: str | None = None,
    quiet: bool = False,
) -> dict[str, Any]:
    flight = load_flight(scenario_path, seed=seed, duration_s=duration_s, detector=detector)
    recording = open_recording(flight, out)
    bar = Progress(f"sitl {flight.scenario.config.name}", stream=None if quiet else sys.stderr)
    try:
        result = fly_lockstep(flight, progress=bar.update, recording=recording)
    finally:
        bar.close()
    summary = summarise(result)
    c = flight.scenario.config
    write_outputs(result, out, summary, f"{c.name}, seed {c.seed}, {result.detector}")
    if not quiet:
        print(one_paragraph(summary))
        print(f"wrote {out / 'summary.json'}, {out / 'trace.csv'}, {out / 'flight.png'}, {out / MCAP_NAME} and {out / TLOG_NAME}")
        if summary["recording"].get("error"):
            print(f"the flight log is incomplete: {summary['recording']['error']}")
    return summary


def _remove_previous_recording(d: Path) -> None:
    """A previous run's flight log in ``d`` goes: a recorder never overwrites one."""
    d.mkdir(parents=True, exist_ok=True)
    for name in (MCAP_NAME, TLOG_NAME):
        (d / name).unlink(missing_ok=True)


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
    flight = load_flight(scenario_path, seed=seed, duration_s=duration_s)
    for d in (out, out / "companion"):  # fly refuses to overwrite a recording
        _remove_previous_recording(d)
    result = fly_realtime(flight, out, backend=backend, autopilot=autopilot, speed=speed, quiet=quiet)
    summary = summarise(result)
    summary.update({"mode": "realtime", "backend": backend, "autopilot": autopilot, "speed": speed})
    c = flight.scenario.config
    write_outputs(result, out, summary, f"{c.name} (real time, {backend}, {autopilot}), seed {c.seed}")
    if not quiet:
        print(one_paragraph(summary))
        print(f"frames dropped {summary['frames_dropped']}; companion latency median {summary['latency_median_ms']:.2f} ms, "
              f"p99 {summary['latency_p99_ms']:.2f} ms; wrote {out} (the companion's recording: flight.mcap, flight.tlog)")  # fmt: skip
    return summary


__all__ = ["ORACLE", "open_recording", "run", "run_realtime", "write_outputs"]
