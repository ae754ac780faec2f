"""A campaign's per-flight files (``avdm_uav.campaign``) and its table's failed flights, without
flying: keys follow the files' contents, writes are atomic, bad files are not results."""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

import pytest

from avdm_common.errors import ConfigError
from avdm_uav.campaign import FlightKey, FlightStore, record
from avdm_uav.commands.compare import campaign_keys, fly_one, table
from tests.conftest import CONFIGS

FLAT = CONFIGS / "scenarios" / "flat.yaml"


def _summary(seed: int, detector: str = "oracle", **over: Any) -> dict[str, Any]:
    base = {"scenario": "flat", "detector": detector, "seed": seed, "crashed": False, "aborted": None, "flew_away": False,
            "agl_min_m": 0.7, "agl_dev_p95": 0.01, "following_ratio": math.nan}  # fmt: skip
    return base | over


def _copy_scenario(tmp_path: Path) -> Path:
    """flat.yaml and the model it names, in tmp_path (scenarios/ and its ../avdm.yaml)."""
    (tmp_path / "scenarios").mkdir()
    shutil.copy(CONFIGS / "avdm.yaml", tmp_path / "avdm.yaml")
    return Path(shutil.copy(FLAT, tmp_path / "scenarios" / "flat.yaml"))


def test_that_an_edited_scenario_or_model_file_gives_other_keys_and_a_moved_one_the_same(tmp_path: Path) -> None:
    scen = _copy_scenario(tmp_path)
    names = lambda: [k.file_name for _, k in campaign_keys([scen], [0, 1], ["avdm-cal", "oracle"], 5.0)]  # noqa: E731
    before = names()
    assert len(set(before)) == 4 and before == [
        k.file_name for _, k in campaign_keys([FLAT], [0, 1], ["avdm-cal", "oracle"], 5.0)
    ]
    scen.write_text(scen.read_text().replace("contrast: 0.8", "contrast: 0.7"))
    edited = names()
    assert not set(edited) & set(before)
    (tmp_path / "avdm.yaml").write_text((tmp_path / "avdm.yaml").read_text() + "\n# refitted\n")
    assert not set(names()) & set(edited)
    assert [k.file_name for _, k in campaign_keys([scen], [0, 1], ["avdm-cal", "oracle"], 6.0)] != names()  # the duration


def test_that_a_bad_scenario_detector_or_seed_list_stops_the_campaign_before_it_flies(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown detector 'nope'"):
        campaign_keys([FLAT], [0], ["nope"], None)
    with pytest.raises(ConfigError, match="seed is given twice"):
        campaign_keys([FLAT], [0, 0], ["oracle"], None)
    with pytest.raises(ConfigError, match="duration_s"):
        campaign_keys([FLAT], [0], ["oracle"], 1e9)
    with pytest.raises(ConfigError, match="also"):
        campaign_keys([FLAT, _copy_scenario(tmp_path)], [0], ["oracle"], None)  # two scenarios named flat


def test_that_a_saved_flight_loads_back_and_a_bad_file_says_why(tmp_path: Path) -> None:
    store = FlightStore(tmp_path)
    key = FlightKey("flat", "a" * 64, "b" * 64, 3, "avdm-cal:no-derotation", 5.0)
    assert store.load(key) == (None, None)
    rec = record(key, summary=_summary(3, "avdm-cal:no-derotation"))
    path = store.save(key, rec)
    assert path.name.startswith("flat-seed3-avdm-cal_no-derotation-") and os.listdir(store.dir) == [
        path.name
    ]  # no temp file left
    assert store.load(key) == (rec, None) and rec["summary"]["following_ratio"] is None  # NaN as null
    other = FlightKey("flat", "c" * 64, "b" * 64, 3, "avdm-cal:no-derotation", 5.0)
    assert other.file_name != key.file_name
    bad: list[tuple[str | bytes, str]] = [
        (path.read_text()[:40], "not JSON"),
        (b"\xff\xfe", "unreadable"),
        ("[]", "not a format-1 flight record"),
        (json.dumps(record(other, summary=_summary(3, "avdm-cal:no-derotation"))), "another flight's record"),
        (json.dumps(rec | {"status": "done"}), "neither"),
        (json.dumps(rec | {"summary": {"scenario": "flat"}}), "lacks"),
        (json.dumps(rec | {"summary": _summary(4, "avdm-cal:no-derotation")}), "not this flight's"),
        (json.dumps(rec | {"status": "failed", "summary": None, "error": ""}), "without its error"),
    ]
    for content, why in bad:
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
        got, problem = store.load(key)
        assert got is None and problem is not None and why in problem, (content, problem)
    with pytest.raises(ValueError, match="not both"):
        record(key, summary=_summary(3), error="x")


def test_that_a_failed_flight_counts_as_failed_and_in_no_statistic() -> None:
    good = [_summary(0, agl_dev_p95=0.02), _summary(1, crashed=True, agl_dev_p95=0.5)]
    failed = [FlightKey("flat", "a" * 64, "b" * 64, 2, "oracle", None).as_dict()]
    text, rows = table(good, ["oracle"], failed)
    cell = rows[0]["oracle"]
    assert (cell["flights"], cell["failed"], cell["crashes"]) == (3, 1, 1)
    assert cell["agl_dev_p95_max"] == 0.5 and cell["agl_dev_p95_median"] == pytest.approx(0.26)
    row = text.splitlines()[3]
    assert row.split()[:4] == ["flat", "|", "1/2", "1!"]
    only_failed = table([], ["oracle"], failed)[1][0]["oracle"]
    assert (only_failed["flights"], only_failed["failed"]) == (1, 1) and math.isnan(only_failed["agl_dev_p95_median"])


def test_that_a_worker_whose_scenario_file_differs_refuses_the_flight(tmp_path: Path) -> None:
    scen = _copy_scenario(tmp_path)
    [(job, key)] = campaign_keys([scen], [0], ["oracle"], 5.0)
    assert Path(job.scenario).is_absolute() and job.files_sha256 == (key.scenario_sha256, key.inputs_sha256)
    scen.write_text(scen.read_text() + "\n# edited after the campaign started\n")
    with pytest.raises(ConfigError, match="the scenario file differs from the campaign's on this worker"):
        fly_one(job)
    (tmp_path / "avdm.yaml").write_text((tmp_path / "avdm.yaml").read_text() + "\n# refitted\n")
    [(job2, _)] = campaign_keys([scen], [0], ["oracle"], 5.0)
    (tmp_path / "avdm.yaml").write_text((tmp_path / "avdm.yaml").read_text() + "\n# and again\n")
    with pytest.raises(ConfigError, match="the model, terrain or texture file differs"):
        fly_one(job2)


def test_that_sigterm_stops_a_campaign_as_ctrl_c_does_and_the_handler_is_put_back() -> None:
    import os
    import signal
    import time

    from avdm_uav.commands.compare import terminate_as_interrupt

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt), terminate_as_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5.0)  # the handler's KeyboardInterrupt ends it at once
    assert signal.getsignal(signal.SIGTERM) is before


def test_that_flights_never_calibrated_are_counted_in_the_table_and_its_json() -> None:
    """gusty_hills: 13 of 100 flights never calibrated and were in no statistic, with no sign of
    them in the table; now the n/a column counts them (NaN or null: never; no key: not known)."""
    good = [_summary(0, calibrated_at_s=4.2, agl_cal_dev_p95=0.3), _summary(1, calibrated_at_s=5.0, agl_cal_dev_p95=0.5),
            _summary(2, calibrated_at_s=math.nan, agl_dev_p95=math.nan), _summary(3, calibrated_at_s=None, agl_dev_p95=None),
            _summary(4)]  # fmt: skip
    text, rows = table(good, ["oracle"])
    cell = rows[0]["oracle"]
    assert cell["never_calibrated"] == 2 and cell["flights"] == 5
    assert cell["agl_cal_dev_p95_median"] == pytest.approx(0.4)
    header, row = text.splitlines()[1].split(), text.splitlines()[3].split()
    assert header[1:5] == ["crash", "fail", "n/a", "away"] and row[2:6] == ["0/5", "0", "2", "0"]
    assert "n/a: flown but never calibrated" in text


def test_that_a_flight_that_skimmed_the_ground_shows_in_the_tables_lowest_agl() -> None:
    """snow_mountain seed 35 flew on at 0.18 m over a 0.75 m set height: not crashed, and its p95
    barely moved. The table's ``min m`` column is the lowest AGL of any flight in the cell."""
    good = [_summary(0, agl_min_m=0.61), _summary(1, agl_min_m=0.18), _summary(2, agl_min_m=math.nan)]
    text, rows = table(good, ["oracle"])
    assert rows[0]["oracle"]["agl_min_m"] == pytest.approx(0.18) and rows[0]["oracle"]["crashes"] == 0
    header, row = text.splitlines()[1].split(), text.splitlines()[3].split()
    assert header[9:13] == ["cal", "p95", "min", "m"] and row[8:10] == ["n/a", "0.180"]  # no cal p95 here
    assert "min m: the lowest AGL of any flight" in text
