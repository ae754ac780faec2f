"""``avdm-uav compare``: the AVDM controller against an oracle (and others) in one table; a
campaign of many flights, on this machine or a Dask cluster, resumable.

Every (scenario, seed, detector) is a lockstep flight with the same control law; the oracle
regulates the true v/h. The flights are tasks on a ``distributed`` cluster
(``avdm_uav.sweep``): a local one of ``jobs`` single-threaded worker processes, or the
workers of a running ``dask scheduler`` (``scheduler``). Each flight is written to
``OUT/flights/`` the moment it finishes (``avdm_uav.campaign``), so a campaign stopped by
Ctrl-C, or by anything else, resumes with the same command: finished flights are read back,
only the missing ones fly. A flight that raised (or whose worker was lost too often) is a
failed flight with its error, counted as failed in the table, never as a result. When every
flight is done: ``compare.json``, the text table and the distribution figures
(``avdm_uav.campaign_plots``).
"""

from __future__ import annotations

import json
import math
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from contextlib import closing, contextmanager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from avdm_common.errors import ConfigError
from avdm_uav.campaign import FAILED, FlightKey, FlightStore, file_sha256, files_sha256, record
from avdm_uav.commands.simflight import ORACLE, SitlFlight, fly_lockstep, load_flight
from avdm_uav.jsonsafe import json_safe
from avdm_uav.progress import Progress
from avdm_uav.sweep import cluster_client, stream_jobs
from sim_bridge.summary import summarise

NO_DEROTATION = ":no-derotation"  # a detector name with this suffix flies without rotation compensation
INTERRUPTED_EXIT = 130  # the shell's code for a command stopped by SIGINT


@dataclass(frozen=True)
class Job:
    scenario: str  # the scenario file's absolute path (the same on every worker's machine)
    seed: int
    detector: str  # a registry name or "oracle", optionally with ":no-derotation"
    duration_s: float | None
    files_sha256: tuple[str, str] | None = None  # the key's (scenario, inputs) digests: the worker checks its files


def _input_files(flight: SitlFlight) -> list[Path]:
    """The files a flight reads besides its scenario file: the model config, a terrain profile, a texture."""
    c, base = flight.scenario.config, flight.scenario.path.parent
    return [flight.settings.model_path] + [
        f if f.is_absolute() else base / f for f in (c.terrain.file, c.texture.file) if f is not None
    ]


def fly_one(job: Job) -> dict[str, Any]:
    """One flight's summary (runs on a worker). A worker whose copy of the scenario or of the
    files it reads differs from the campaign's (another checkout, an edit since) refuses it."""
    name = job.detector.removesuffix(NO_DEROTATION)
    flight = load_flight(job.scenario, seed=job.seed, duration_s=job.duration_s, detector=name,
                         derotation=False if job.detector.endswith(NO_DEROTATION) else None)  # fmt: skip
    if job.files_sha256 is not None:
        here = (file_sha256(flight.scenario.path), files_sha256(_input_files(flight)))
        if here != job.files_sha256:
            which = "the scenario file" if here[0] != job.files_sha256[0] else "the model, terrain or texture file"
            raise ConfigError(f"{job.scenario}: {which} differs from the campaign's on this worker ({socket.gethostname()})")
    summary = summarise(fly_lockstep(flight))
    summary["detector"] = job.detector
    return summary


@dataclass
class CampaignResult:
    """What a run of a campaign did; ``interrupted``: stopped by Ctrl-C before the table."""

    total: int  # flights in the campaign
    flown: int = 0  # flown by this run (failed ones included)
    reused: int = 0  # finished before this run, read back
    reflown: list[Path] = field(default_factory=list)  # files that were not finished flights (corrupt, partial), flown again
    summaries: list[dict[str, Any]] = field(default_factory=list)  # the good flights, in campaign order
    failed: list[dict[str, Any]] = field(default_factory=list)  # the failed flights' records
    interrupted: bool = False
    text: str = ""  # the table
    files: list[Path] = field(default_factory=list)  # compare.json and the figures

    @property
    def done(self) -> int:
        return len(self.summaries) + len(self.failed)


def _values(mine: Sequence[dict[str, Any]], key: str) -> np.ndarray:
    return np.array([s[key] for s in mine if s.get(key) is not None and math.isfinite(s[key])], dtype=float)


def _stat(values: np.ndarray, how: str) -> float:
    if not values.size:
        return math.nan
    return float(np.median(values) if how == "median" else np.max(values) if how == "max" else np.min(values))


def table(summaries: Sequence[dict[str, Any]], detectors: Sequence[str],
          failed: Sequence[dict[str, Any]] = ()) -> tuple[str, list[dict[str, Any]]]:  # fmt: skip
    """One row per scenario, one cell per detector: flights, failed flights (they raised: no
    result, in no statistic), flights never calibrated (``n/a``: no omega_set, so in no height
    statistic), crashes, fly-aways, then what a summary leads with (agl_dev_p95:
    the 95th percentile of |AGL / h_ref - 1|), the lowest AGL of any flight (a flight that skimmed
    the ground and flew on is not crashed, and a short skim barely moves a p95), the following
    ratio, the pitch-rate spread and the share of the rotational error removed. ``failed``: failed flights' ``key`` dicts."""
    rows: list[dict[str, Any]] = []
    names = [s["scenario"] for s in summaries] + [k["scenario_name"] for k in failed]
    for scen in dict.fromkeys(names):
        row: dict[str, Any] = {"scenario": scen}
        for det in detectors:
            mine = [s for s in summaries if s["scenario"] == scen and s["detector"] == det]
            n_failed = sum(1 for k in failed if k["scenario_name"] == scen and k["detector"] == det)
            row[det] = {
                "flights": len(mine) + n_failed,
                "failed": n_failed,
                "crashes": sum(bool(s["crashed"]) for s in mine),
                "flew_away": sum(bool(s.get("flew_away")) for s in mine),
                "aborted": sum(bool(s["aborted"]) for s in mine),
                "never_calibrated": sum(1 for s in mine if _never_calibrated(s)),
                "agl_dev_p95_median": _stat(_values(mine, "agl_dev_p95"), "median"),
                "agl_dev_p95_max": _stat(_values(mine, "agl_dev_p95"), "max"),
                "agl_cal_dev_p95_median": _stat(_values(mine, "agl_cal_dev_p95"), "median"),
                "following_ratio_median": _stat(_values(mine, "following_ratio"), "median"),
                "following_ratio_max": _stat(_values(mine, "following_ratio"), "max"),
                "agl_rel_rms_median": _stat(_values(mine, "agl_rel_rms"), "median"),
                "agl_min_m": _stat(_values(mine, "agl_min_m"), "min"),
                "pitch_rate_std_median_deg_s": _stat(_values(mine, "pitch_rate_std_deg_s"), "median"),
                "rotation_removed_median": _stat(_values(mine, "rotation_removed"), "median"),
            }
        rows.append(row)
    f = lambda x: "  n/a" if not math.isfinite(x) else f"{x:5.3f}"  # noqa: E731
    head = f"{'scenario':<16}" + "".join(f" | {d:^85}" for d in detectors)
    sub = f"{'':<16}" + "".join(f" | {'crash':>7} {'fail':>4} {'n/a':>4} {'away':>4} {'p95 med':>7} {'p95 max':>7} {'cal p95':>7} "
                                 f"{'min m':>7} {'ratio':>6} {'q std':>6} {'derot':>6}" for _ in detectors)  # fmt: skip
    lines = [head, sub, "-" * len(sub)]
    for r in rows:
        cells = ""
        for d in detectors:
            c = r[d]
            crash = f"{c['crashes']}/{c['flights'] - c['failed']}"
            fail = f"{c['failed']}!" if c["failed"] else "0"
            cells += (f" | {crash:>7} {fail:>4} {c['never_calibrated']:>4} {c['flew_away']:>4} {f(c['agl_dev_p95_median']):>7} "
                      f"{f(c['agl_dev_p95_max']):>7} {f(c['agl_cal_dev_p95_median']):>7} "
                      f"{f(c['agl_min_m']):>7} {f(c['following_ratio_median']):>6} "
                      f"{c['pitch_rate_std_median_deg_s']:>6.2f} {f(c['rotation_removed_median']):>6}")  # fmt: skip
        lines.append(f"{r['scenario']:<16}{cells}")
    lines.append("crash: crashed / flown to the end; fail: flights that raised (no result, in no statistic); "
                 "n/a: flown but never calibrated (no omega_set: in no height statistic); "
                 "p95: agl_dev_p95 = 95th percentile of |AGL / h_ref - 1|, h_ref = v / omega_set; "
                 "cal p95: agl_cal_dev_p95 (median), the same of |AGL / AGL at calibration - 1|; min m: the lowest AGL of any flight, m; ratio: following_ratio "
                 "(median); q std: pitch-rate spread, deg/s; derot: share of the rotational error removed")  # fmt: skip
    return "\n".join(lines), rows


def _never_calibrated(summary: dict[str, Any]) -> bool:
    """A flight that ended without omega_set (its calibration never finished, or failed): it has
    no height statistic, so the table counts it (a summary without the key says nothing)."""
    if "calibrated_at_s" not in summary:
        return False
    cal = summary["calibrated_at_s"]
    return not (isinstance(cal, (int, float)) and math.isfinite(cal))


def _check_detectors(detectors: Sequence[str]) -> None:
    from avdm_uav.detectors import available_detectors

    known = (*available_detectors(), ORACLE)
    for d in detectors:
        if d.removesuffix(NO_DEROTATION) not in known:
            raise ConfigError(
                f"--detectors: unknown detector {d!r}; available: {', '.join(known)} (each also as NAME{NO_DEROTATION})"
            )
    if not detectors or len(set(detectors)) != len(detectors):
        raise ConfigError(f"--detectors: give each detector once, got {', '.join(detectors) or 'none'}")


def campaign_keys(scenarios: Sequence[Path], seeds: Sequence[int], detectors: Sequence[str],
                  duration_s: float | None) -> list[tuple[Job, FlightKey]]:  # fmt: skip
    """Every flight of the campaign with its key, after checking every scenario (both sides,
    with the duration override) and detector: a bad one stops the campaign before it flies."""
    _check_detectors(detectors)
    if len(set(seeds)) != len(seeds):
        raise ConfigError("--seeds: a seed is given twice")
    out: list[tuple[Job, FlightKey]] = []
    names: dict[str, Path] = {}
    for p in scenarios:
        flight = load_flight(p, duration_s=duration_s)  # the seed only moves things about; each seed is checked as it flies
        c = flight.scenario.config
        if c.name in names:
            raise ConfigError(f"{p}: scenario name {c.name!r} is also {names[c.name]}'s: the table needs one name per scenario")
        names[c.name] = Path(p)
        shas = (file_sha256(flight.scenario.path), files_sha256(_input_files(flight)))
        for s in seeds:
            for d in detectors:
                job = Job(str(flight.scenario.path), s, d, duration_s, shas)
                out.append((job, FlightKey(c.name, *shas, s, d, duration_s)))
    return out


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM (``kill``, a batch scheduler, a container stopping) stops a campaign as Ctrl-C
    does, finished flights kept; the previous handler is back afterwards. Only in the main
    thread (where Python runs signal handlers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run(
    scenarios: Sequence[Path],
    seeds: Sequence[int],
    out: Path,
    detectors: Sequence[str] = ("avdm-cal", "oracle"),
    duration_s: float | None = None,
    jobs: int = 2,
    quiet: bool = False,
    scheduler: str | None = None,
    retry_failed: bool = False,
    figures: bool = True,
    fly: Callable[[Job], dict[str, Any]] = fly_one,
    log: TextIO | None = None,
) -> CampaignResult:
    """Fly the campaign's missing flights and, once all are done, write its table.

    ``jobs``: worker processes of the local cluster (1 and no ``scheduler``: the flights fly
    in this process); ``scheduler``: the address of a running ``dask scheduler`` instead.
    ``retry_failed``: fly the failed flights of an earlier run again. ``fly`` flies one job
    (a module-level function: it is sent to the workers). Messages go to ``log`` (stderr).
    Ctrl-C stops it cleanly: ``interrupted`` is set and the finished flights stay on disk.
    """
    log = sys.stderr if log is None else log
    work = campaign_keys(scenarios, seeds, detectors, duration_s)
    out.mkdir(parents=True, exist_ok=True)
    store = FlightStore(out)
    res = CampaignResult(total=len(work))
    records: dict[FlightKey, dict[str, Any]] = {}
    pending: list[tuple[Job, FlightKey]] = []
    for job, key in work:
        rec, why = store.load(key)
        if why is not None:
            res.reflown.append(store.path(key))
            print(f"avdm-uav compare: warning: {store.path(key)}: {why}; flying it again", file=log)
        if rec is not None and not (retry_failed and rec["status"] == FAILED):
            records[key] = rec
        else:
            pending.append((job, key))
    res.reused = len(records)
    t0 = time.perf_counter()
    keys = {job: key for job, key in pending}
    progress = Progress(f"compare: {len(pending)} flights", None if quiet else log)
    try:
        use_cluster = scheduler is not None or (jobs > 1 and len(pending) > 1)
        with terminate_as_interrupt(), cluster_client(scheduler, jobs) if use_cluster else nullcontext() as client:
            progress.update(0, len(pending))
            with closing(stream_jobs(fly, [j for j, _ in pending], client)) as results:
                for job, result in results:
                    key = keys[job]
                    if isinstance(result, BaseException):
                        tb = "".join(traceback.format_exception(result))
                        rec = record(key, error=_one_line(result)) | {"traceback": tb}
                        print(f"avdm-uav compare: flight {key.scenario_name} seed {key.seed} {key.detector} failed: "
                              f"{rec['error']}", file=log)  # fmt: skip
                    else:
                        rec = record(key, summary=result)
                    store.save(key, rec)
                    records[key] = rec
                    res.flown += 1
                    progress.update(res.flown, len(pending))
    except KeyboardInterrupt:
        progress.close()
        for _, key in pending:  # a flight saved just as the interruption came
            if key not in records and (rec := store.load(key)[0]) is not None:
                records[key] = rec
        _collect(res, work, records)
        print(f"avdm-uav compare: interrupted: {res.done} of {res.total} flights done (kept in {store.dir}); "
              f"run the same command again to fly the other {res.total - res.done}", file=log)  # fmt: skip
        res.interrupted = True
        return res
    progress.close()
    _collect(res, work, records)
    res.text, rows = table(res.summaries, detectors, [r["key"] for r in res.failed])
    doc = {
        "scenarios": [str(p) for p in scenarios],
        "seeds": list(seeds),
        "detectors": list(detectors),
        "duration_s": duration_s,
        "flights_total": res.total,
        "flown_now": res.flown,
        "reused": res.reused,
        "reflown_corrupt": len(res.reflown),
        "failed_flights": len(res.failed),
        "wall_s": round(time.perf_counter() - t0, 2),
        "table": rows,
        "flights": res.summaries,
        "failed": [{**r["key"], "error": r["error"]} for r in res.failed],
    }
    path = out / "compare.json"
    path.write_text(json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n")
    res.files = [path]
    if figures:
        from avdm_uav.campaign_plots import write_distributions

        res.files += write_distributions(res.summaries, [r["key"] for r in res.failed], detectors, out)
    if not quiet:
        print(res.text)
        print(f"{res.total} flights ({res.flown} flown now in {doc['wall_s']:.1f} s, {res.reused} finished before, "
              f"{len(res.failed)} failed); wrote {', '.join(str(p) for p in res.files)}")  # fmt: skip
    return res


def _collect(res: CampaignResult, work: Sequence[tuple[Job, FlightKey]], records: dict[FlightKey, dict[str, Any]]) -> None:
    """The finished flights in campaign order: good ones' summaries, failed ones' records."""
    for _, key in work:
        rec = records.get(key)
        if rec is None:
            continue
        if rec["status"] == FAILED:
            res.failed.append(rec)
        else:
            res.summaries.append(rec["summary"])
