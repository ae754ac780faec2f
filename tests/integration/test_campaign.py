"""Campaigns on a Dask distributed cluster (``avdm-uav compare``): streamed, resumable,
interrupted by a real SIGINT, flown on a separately started scheduler, corrupt files flown
again, failed flights counted as failed.

Twenty real lockstep flights (two scenarios, five seeds, avdm-cal and the oracle) of 5 s:
the shortest that still calibrates (at 4.52 s) and so has an agl_dev_p95. A test-owned
``distributed.LocalCluster`` of two single-threaded workers is the "separately started
scheduler"; the interrupted run is the CLI in a subprocess with its own local cluster.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from avdm_uav.campaign import FLIGHTS_DIR
from avdm_uav.cli import main
from avdm_uav.commands import compare
from avdm_uav.sweep import RESOURCE, WORKER_ENV
from tests.conftest import CONFIGS, REPO

pytestmark = pytest.mark.slow

SCENARIOS = [CONFIGS / "scenarios" / "flat.yaml", CONFIGS / "scenarios" / "grating_hills.yaml"]
SEEDS = list(range(5))
DETECTORS = ["avdm-cal", "oracle"]
DURATION_S = 5.0
TOTAL = len(SCENARIOS) * len(SEEDS) * len(DETECTORS)
ARGS = [*map(str, SCENARIOS), "--seeds", "0-4", "--detectors", ",".join(DETECTORS), "--duration", str(DURATION_S)]
WALL_KEYS = ("wall_s", "realtime_factor")  # the only summary values that depend on the machine's load


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, resources={RESOURCE: 1}, env=WORKER_ENV,
                      dashboard_address=None) as c:  # fmt: skip
        yield c


@pytest.fixture(scope="module")
def reference(cluster: Any, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The campaign flown uninterrupted through the CLI on the test's scheduler."""
    out = tmp_path_factory.mktemp("reference")
    assert main(["compare", *ARGS, "--out", str(out), "--scheduler", cluster.scheduler_address]) == 0
    return out


def _doc(out: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((out / "compare.json").read_text())
    return doc


def _flights(out: Path) -> dict[str, tuple[int, bytes]]:
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted((out / FLIGHTS_DIR).glob("*.json"))}


def _same_results(a: Path, b: Path) -> None:
    """The same table and the same flights, bit for bit but for the wall times."""
    da, db = _doc(a), _doc(b)
    assert da["table"] == db["table"]
    strip = lambda fl: [{k: v for k, v in f.items() if k not in WALL_KEYS} for f in fl]  # noqa: E731
    assert strip(da["flights"]) == strip(db["flights"])
    assert da["failed"] == db["failed"] == []


def test_that_a_campaign_flies_on_a_separately_started_scheduler(reference: Path) -> None:
    doc = _doc(reference)
    assert doc["flights_total"] == doc["flown_now"] == TOTAL and doc["reused"] == 0
    assert len(_flights(reference)) == TOTAL
    assert [(f["scenario"], f["seed"], f["detector"]) for f in doc["flights"]] == [
        (p.stem, s, d) for p in SCENARIOS for s in SEEDS for d in DETECTORS
    ]
    for row in doc["table"]:
        for d in DETECTORS:
            cell = row[d]
            assert cell["flights"] == len(SEEDS) and cell["failed"] == 0
            assert cell["agl_dev_p95_median"] is not None  # 5 s is enough to calibrate and be judged
    for name in ("dist_agl_dev_p95.png", "dist_following_ratio.png"):
        assert (reference / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _interrupt_after(out: Path, n_files: int) -> tuple[int, str]:
    """The CLI with its own local cluster, in its own process group, SIGINT to the whole
    group (as a terminal's Ctrl-C) once ``n_files`` flights are on disk."""
    proc = subprocess.Popen([str(Path(sys.executable).parent / "avdm-uav"), "compare", *ARGS, "--out", str(out), "--jobs", "2"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, process_group=0,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # fmt: skip  # a background shell ignores SIGINT
    deadline = time.monotonic() + 120.0
    while len(list((out / FLIGHTS_DIR).glob("*.json"))) < n_files:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no flights written"
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    for _ in range(100):  # the workers are in the group: once all are gone, the cluster was closed
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail("worker processes outlived the interrupted campaign")
    return proc.returncode, err


def test_that_an_interrupted_campaign_resumes_flying_only_the_missing_flights(
    cluster: Any, reference: Path, tmp_path: Path
) -> None:
    out = tmp_path / "campaign"
    rc, err = _interrupt_after(out, 6)
    assert rc == compare.INTERRUPTED_EXIT
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    last = err.strip().splitlines()[-1]
    before = _flights(out)
    done = len(before)
    assert 6 <= done < TOTAL
    assert last.startswith(f"avdm-uav compare: interrupted: {done} of {TOTAL} flights done")
    assert f"fly the other {TOTAL - done}" in last and not (out / "compare.json").exists()

    res = compare.run(SCENARIOS, SEEDS, out, DETECTORS, DURATION_S, scheduler=cluster.scheduler_address, quiet=True)
    assert (res.flown, res.reused, res.reflown, res.interrupted) == (TOTAL - done, done, [], False)
    after = _flights(out)
    assert len(after) == TOTAL
    assert {k: after[k] for k in before} == before  # finished flights neither flown nor rewritten
    _same_results(out, reference)

    again = compare.run(SCENARIOS, SEEDS, out, DETECTORS, DURATION_S, jobs=1, quiet=True, figures=False)
    assert (again.flown, again.reused) == (0, TOTAL) and _flights(out) == after


def test_that_a_corrupt_or_partial_flight_file_is_flown_again(
    cluster: Any, reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "campaign"
    shutil.copytree(reference / FLIGHTS_DIR, out / FLIGHTS_DIR)
    files = sorted((out / FLIGHTS_DIR).glob("*.json"))
    partial, garbage, foreign = files[0], files[7], files[12]
    partial.write_bytes(partial.read_bytes()[: partial.stat().st_size // 2])  # a write cut short
    garbage.write_bytes(b"\x00\xff not json")
    foreign.write_text(files[3].read_text())  # another flight's record under this one's name
    res = compare.run(SCENARIOS, SEEDS, out, DETECTORS, DURATION_S, scheduler=cluster.scheduler_address, quiet=True)
    err = capsys.readouterr().err
    assert sorted(res.reflown) == sorted([partial, garbage, foreign]) and res.flown == 3
    for p in (partial, garbage, foreign):
        assert f"warning: {p}: " in err
    assert "not JSON" in err and "another flight's record" in err
    _same_results(out, reference)
    assert compare.run(SCENARIOS, SEEDS, out, DETECTORS, DURATION_S, jobs=1, quiet=True, figures=False).flown == 0


def fly_or_raise(job: compare.Job) -> dict[str, Any]:
    """A real flight, but seed 1's raises (as a flight that hits a bug would)."""
    if job.seed == 1:
        raise RuntimeError("simulated failure\nover two lines")
    return compare.fly_one(job)


def test_that_a_flight_that_raises_is_a_failed_flight_not_a_crashed_campaign(cluster: Any, tmp_path: Path) -> None:
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import this test module
    try:
        scen, seeds = [SCENARIOS[0]], [0, 1]
        res = compare.run(scen, seeds, tmp_path, ["oracle"], DURATION_S, scheduler=cluster.scheduler_address,
                          fly=fly_or_raise, quiet=True)  # fmt: skip
        assert (len(res.summaries), len(res.failed), res.interrupted) == (1, 1, False)
        doc = _doc(tmp_path)
        cell = doc["table"][0]["oracle"]
        assert (cell["flights"], cell["failed"], cell["crashes"]) == (2, 1, 0)
        assert doc["failed"][0]["seed"] == 1 and doc["failed"][0]["error"] == "RuntimeError: simulated failure over two lines"
        assert [f["seed"] for f in doc["flights"]] == [0]  # the failed one is in no statistic
        row = next(line for line in res.text.splitlines() if line.startswith("flat"))
        assert "0/1" in row and "1!" in row  # crash: 0 of the 1 flown to the end; 1 failed
        rec = json.loads(next((tmp_path / FLIGHTS_DIR).glob("flat-seed1-*.json")).read_text())
        assert rec["status"] == "failed" and "simulated failure" in rec["traceback"]
        # a failed flight is finished: a re-run does not fly it, unless asked to
        assert compare.run(scen, seeds, tmp_path, ["oracle"], DURATION_S, jobs=1, fly=fly_or_raise, quiet=True,
                           figures=False).flown == 0  # fmt: skip
        retried = compare.run(scen, seeds, tmp_path, ["oracle"], DURATION_S, jobs=1, fly=fly_or_raise, quiet=True,
                              figures=False, retry_failed=True)  # fmt: skip
        assert (retried.flown, len(retried.failed)) == (1, 1)
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def test_that_a_flight_whose_worker_dies_is_flown_again_on_another(cluster: Any, reference: Path, tmp_path: Path) -> None:
    import threading

    from distributed import Client

    results: list[compare.CampaignResult] = []
    run = threading.Thread(target=lambda: results.append(compare.run(
        [SCENARIOS[0]], [0], tmp_path, ["avdm-cal"], DURATION_S, scheduler=cluster.scheduler_address, quiet=True, figures=False)))  # fmt: skip
    with Client(cluster.scheduler_address) as client:
        pids = client.run(os.getpid)
        run.start()
        deadline = time.monotonic() + 60.0
        while not (busy := [w for w, tasks in client.processing().items() if tasks]):
            assert time.monotonic() < deadline and run.is_alive(), "the flight never started"
            time.sleep(0.05)
        time.sleep(0.3)  # mid-flight: a 5 s flat flight takes about a second of wall time once warm (1 s raced its end)
        os.kill(pids[busy[0]], signal.SIGKILL)
        run.join(timeout=120)
        removed = [e for _, e in client.get_events(busy[0]) if e.get("action") == "remove-worker"]
    assert removed and removed[0]["processing-tasks"], "the worker died with no flight on it"
    assert not run.is_alive()
    [res] = results
    assert (res.flown, len(res.summaries), res.failed) == (1, 1, [])
    strip = lambda f: {k: v for k, v in f.items() if k not in WALL_KEYS}  # noqa: E731
    mine = next(f for f in _doc(reference)["flights"] if (f["scenario"], f["seed"], f["detector"]) == ("flat", 0, "avdm-cal"))
    assert strip(res.summaries[0]) == strip(mine)  # flown again from the start, the same flight
