"""Flight logs end to end: a SITL flight's MCAP and tlog read back by their own libraries'
readers, ``avdm-uav replay`` over them, over videos and image folders the tests write, and
over logs that were cut, corrupted or written by someone else."""

from __future__ import annotations

import base64
import collections
import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from avdm_common.mavwire import read_tlog
from avdm_uav.cli import main
from avdm_uav.commands import replay as replay_cmd
from avdm_uav.commands import sitl
from avdm_uav.flightlog import read_flight
from avdm_uav.replay import ReplayFrames, controller_start_seq, model_from_log, replay
from avdm_uav.stimuli import Eye, Imaging, Texture, TextureKind, texture_frames
from tests.conftest import CONFIGS

pytestmark = pytest.mark.slow

FLAT = CONFIGS / "scenarios" / "flat.yaml"
HILLS = CONFIGS / "scenarios" / "grating_hills.yaml"
FLIGHT_S = 7.0  # past the take-over, the acceleration out of the hover and the calibration (about 4.6 s)
RATE_HZ = 200


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """A short recorded SITL flight over the grating hills (past calibration, so commands vary)."""
    out = tmp_path_factory.mktemp("sitl")
    summary = sitl.run(HILLS, out, duration_s=FLIGHT_S, quiet=True)
    return out, summary


def _replay(source: Path, out: Path, *args: str) -> tuple[int, dict | None]:
    rc = main(["replay", str(source), "--out", str(out), *args])
    doc = json.loads((out / "replay.json").read_text()) if (out / "replay.json").is_file() else None
    return rc, doc


# -- the recording, read by the mcap and pymavlink readers alone ---------------------------------
def test_that_the_mcap_reader_alone_finds_every_frame_estimate_and_command_under_foxglove_schemas(flight) -> None:
    out, summary = flight
    counts: collections.Counter[str] = collections.Counter()
    schemas: dict[str, str] = {}
    with (out / "flight.mcap").open("rb") as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name for a in reader.iter_attachments()}
        first_image = None
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] += 1
            schemas[channel.topic] = schema.name if schema else ""
            if channel.topic == "/camera/image" and first_image is None:
                first_image = json.loads(message.data)
    n = int(FLIGHT_S * RATE_HZ)
    assert "avdm-uav" in header.library and "mcap" in header.library  # our recorder on the mcap library
    assert summary["frames"] == n
    assert counts["/camera/image"] == counts["/avdm/estimate"] == counts["/avdm/command"] == n
    assert schemas["/camera/image"] == "foxglove.RawImage"
    assert first_image["encoding"] == "mono8" and (first_image["height"], first_image["width"]) == (66, 60)
    assert first_image["step"] == 60 and len(base64.b64decode(first_image["data"])) == 66 * 60
    assert any(t.startswith("/mavlink/") for t in counts)  # the vehicle's telemetry the companion received
    assert counts["/mavlink/HEARTBEAT"] >= FLIGHT_S - 1  # at 1 Hz
    assert "avdm-uav" in metadata and "model" in metadata["avdm-uav"] and "controller" in metadata["avdm-uav"]
    assert {"grating_hills.yaml", "avdm.yaml"} <= attachments


def test_that_pymavlink_reads_the_tlog_in_both_directions(flight) -> None:
    out, _ = flight
    records = read_tlog(out / "flight.tlog")
    by_sender = collections.defaultdict(collections.Counter)
    for _t, m in records:
        by_sender[(m.get_srcSystem(), m.get_srcComponent())][m.get_type()] += 1
    vehicle = by_sender[(1, 1)]
    companion = next(c for k, c in by_sender.items() if k != (1, 1))
    assert vehicle["HEARTBEAT"] >= FLIGHT_S - 1 and vehicle["DISTANCE_SENSOR"] > 0
    assert companion["HEARTBEAT"] >= FLIGHT_S - 1
    assert companion["SET_POSITION_TARGET_LOCAL_NED"] > 0.8 * FLIGHT_S * 50  # climb-rate setpoints at the session rate
    times = [t for t, _ in records]
    assert times == sorted(times) and times[-1] - times[0] == pytest.approx(FLIGHT_S, abs=0.5)


# -- replay of a recorded flight ------------------------------------------------------------------
def test_that_replaying_a_flight_with_its_own_config_reproduces_every_estimate_and_command(flight, tmp_path: Path) -> None:
    out, summary = flight
    rc, doc = _replay(out / "flight.mcap", tmp_path)
    assert rc == 0
    c = doc["comparison"]
    assert c["identical"] is True and c["max_abs_diff_deg_s"] == 0.0 and c["validity_differs"] == 0
    # valid in both wherever there was motion to see: the hover and the acceleration before the
    # cruise (about a quarter of this 7 s flight) are not confident since issue 11 (docs/SAFETY.md)
    assert c["compared"] == summary["frames"] and c["both_valid"] > 0.65 * summary["frames"]
    assert doc["controller"]["identical"] is True and doc["controller"]["compared"] > 0
    assert doc["controller"]["omega_set_deg_s"] == pytest.approx(summary["omega_set_deg_s"], rel=1e-12)
    assert all(e["omega_deg_s"] == e["logged_omega_deg_s"] for e in doc["estimates"])
    assert (tmp_path / "replay.png").stat().st_size > 10_000


def test_that_replay_resets_the_controller_where_the_logged_commands_became_the_controllers(flight) -> None:
    out, summary = flight
    log = read_flight(out / "flight.mcap")
    active = [c["seq"] for c in log.commands if c["active"]]
    neutral = [c["seq"] for c in log.commands if not c["active"]]
    assert active and neutral and max(neutral) < min(active)  # streamed neutral setpoints, then the controller's
    assert controller_start_seq(log) == min(active)
    assert controller_start_seq(dataclasses.replace(log, events=[])) == min(active)  # data, not an event's text
    frames = ReplayFrames("mcap", "flight", [(f.seq, f.t_s, f.frame) for f in log.frames], RATE_HZ, log)
    model, companion, controller, shape = model_from_log(log)
    r = replay(frames, model, companion.detector, companion, shape, controller)
    assert r.controller["identical"] is True and r.controller["compared"] == len(active)
    assert r.controller["omega_set_deg_s"] == summary["omega_set_deg_s"]


def test_that_another_config_replays_the_same_frames_and_shows_both(flight, tmp_path: Path) -> None:
    out, _ = flight
    rc, doc = _replay(out / "flight.mcap", tmp_path, "--config", str(CONFIGS / "avdm_paper.yaml"))
    assert rc == 0
    assert doc["detector"] == "avdm"  # the paper config decodes with eq 9
    assert doc["comparison"]["identical"] is False
    logged = [e["logged_omega_deg_s"] for e in doc["estimates"]]
    # the flight's own estimates, beside the new ones (all but the hover before the cruise: no motion to see)
    assert sum(v is not None for v in logged) > 0.65 * len(logged)
    assert doc["summary"]["frames"] == len(logged)


def test_that_a_peer_detector_replays_a_flight_with_its_shipped_fit(flight, tmp_path: Path) -> None:
    out, summary = flight
    rc, doc = _replay(out / "flight.mcap", tmp_path, "--detector", "hr-balanced")
    assert rc == 0 and doc["detector"] == "hr-balanced" and doc["comparison"]["identical"] is False
    # fitted on gratings, the peer lands within a factor of two of the flight's omega (unfitted it is ~0.1 deg/s)
    assert 0.5 < doc["summary"]["omega_median_deg_s"] / summary["omega_set_deg_s"] < 2.0


def test_that_a_cut_log_replays_up_to_the_cut_and_says_so(flight, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, summary = flight
    data = (out / "flight.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    rc, doc = _replay(cut, tmp_path / "r")
    assert rc == 0
    assert doc["recovered"] is True and "truncated" in doc["problem"]
    assert 0.3 * summary["frames"] < doc["summary"]["frames"] < summary["frames"]
    assert doc["comparison"]["identical"] is True and doc["comparison"]["missing_frames"] == 0
    assert "warning:" in capsys.readouterr().err


def test_that_a_corrupt_chunk_is_skipped_and_the_gap_reported(flight, tmp_path: Path) -> None:
    out, summary = flight
    data = bytearray((out / "flight.mcap").read_bytes())
    middle = len(data) // 2
    data[middle : middle + 64] = bytes(64)
    bad = tmp_path / "corrupt.mcap"
    bad.write_bytes(bytes(data))
    rc, doc = _replay(bad, tmp_path / "r")
    assert rc == 0 and doc["recovered"] is True and "corrupt" in doc["problem"]
    c = doc["comparison"]
    assert c["missing_frames"] > 0 and doc["summary"]["frames"] == summary["frames"] - c["missing_frames"]


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (b"", "empty"),
        (b"not an mcap file at all, just text\n" * 10, "not an MCAP file"),
        (b"\x89MCAP0\r\n" + bytes(range(256)) * 4, "not a flight recorded by avdm-uav"),
    ],
)
def test_that_files_that_are_no_flight_log_exit_2_naming_the_file(tmp_path: Path, content: bytes, expected: str,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(content)
    rc, doc = _replay(bad, tmp_path / "r")
    err = capsys.readouterr().err
    assert rc == 2 and doc is None
    assert str(bad) in err and expected in err


def test_that_another_programs_mcap_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    foreign = tmp_path / "lidar.mcap"
    with foreign.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="someone-else")
        sid = w.register_schema("sensor_msgs/PointCloud2", "jsonschema", b"{}")
        cid = w.register_channel("/lidar", "json", sid)
        for k in range(10):
            w.add_message(cid, log_time=k, publish_time=k, data=b"{}")
        w.finish()
    rc, _ = _replay(foreign, tmp_path / "r")
    err = capsys.readouterr().err
    assert rc == 2 and str(foreign) in err and "not a flight recorded by avdm-uav" in err


# -- videos and image folders ---------------------------------------------------------------------
def _grating(rows: int, cols: int, pitch_deg: float, period_deg: float, omega_deg_s: float, t_s: float) -> np.ndarray:
    y_deg = np.arange(rows)[:, None] * pitch_deg - omega_deg_s * t_s  # the scene moves top to bottom
    img = 127.0 + 100.0 * np.sin(2 * np.pi * y_deg / period_deg)
    return np.repeat(img, cols, axis=1).astype(np.uint8)


def test_that_a_video_at_another_resolution_is_resampled_and_decoded(tmp_path: Path) -> None:
    """A 1 deg/px downward video of a grating moving at 100 deg/s, told its field of view."""
    video = tmp_path / "down.avi"
    rows, cols = 132, 120
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), RATE_HZ, (cols, rows), False)
    assert w.isOpened()
    for k in range(400):
        w.write(_grating(rows, cols, 1.0, 30.0, 100.0, k / RATE_HZ))
    w.release()
    rc, doc = _replay(video, tmp_path / "r", "--fov-deg", str(rows))
    assert rc == 0 and doc["kind"] == "video"
    assert (doc["model"]["rows"], doc["model"]["cols"], doc["model"]["pixel_pitch_deg"]) == (66, 60, 2.0)
    assert doc["summary"]["frames"] == 400 and doc["summary"]["valid_fraction"] > 0.9
    assert doc["summary"]["omega_median_deg_s"] == pytest.approx(100.0, rel=0.05)
    assert doc["controller"]["identical"] is None  # nothing logged to compare with
    assert (tmp_path / "r" / "replay.png").is_file()


def test_that_an_image_folder_replays_in_name_order_at_the_given_rate(tmp_path: Path) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(300):  # written in reverse, so only sorting by name gives the motion
        j = 299 - k
        cv2.imwrite(str(folder / f"img_{j:04d}.png"), _grating(66, 60, 2.0, 30.0, 150.0, j / RATE_HZ))
    rc, doc = _replay(folder, tmp_path / "r", "--rate", str(RATE_HZ))
    assert rc == 0 and doc["kind"] == "folder" and doc["summary"]["frames"] == 300
    assert doc["summary"]["omega_median_deg_s"] == pytest.approx(150.0, rel=0.05)
    assert [e["t_s"] for e in doc["estimates"][:3]] == pytest.approx([0.0, 0.005, 0.01])


def test_that_a_folder_with_mixed_sizes_replays_up_to_the_odd_image_and_warns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(60):
        shape = (66, 60) if k != 40 else (48, 64)
        img = _grating(66, 60, 2.0, 30.0, 150.0, k / RATE_HZ) if k != 40 else np.zeros(shape, np.uint8)
        cv2.imwrite(str(folder / f"img_{k:04d}.png"), img)
    rc, doc = _replay(folder, tmp_path / "r", "--rate", str(RATE_HZ))
    err = capsys.readouterr().err
    assert rc == 0 and doc["summary"]["frames"] == 40
    assert "img_0040.png" in doc["problem"] and "same size" in doc["problem"] and "img_0040.png" in err


@pytest.mark.parametrize("case", ["empty-folder", "no-rate", "unreadable-video", "missing"])
def test_that_sources_that_cannot_be_replayed_exit_2_naming_them(
    tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    if case == "empty-folder":
        src, args, expected = tmp_path / "empty", ["--rate", "200"], "no image files"
        src.mkdir()
        (src / "notes.txt").write_text("not an image")
    elif case == "no-rate":
        src, args, expected = tmp_path / "frames", [], "--rate"
        src.mkdir()
        cv2.imwrite(str(src / "a.png"), np.zeros((66, 60), np.uint8))
    elif case == "unreadable-video":
        src, args, expected = tmp_path / "broken.mp4", [], "cannot open"
        src.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    else:
        src, args, expected = tmp_path / "nowhere.avi", [], "no such file"
    rc, doc = _replay(src, tmp_path / "r", *args)
    err = capsys.readouterr().err
    assert rc == 2 and doc is None
    assert str(src) in err and expected in err


def test_that_an_unwritable_output_is_an_error_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    rc = main(["sitl", str(FLAT), "--duration", "1", "--out", str(blocker / "out")])
    assert rc == 2 and "cannot record the flight" in capsys.readouterr().err
    rc = main(["replay", str(tmp_path), "--rate", "200", "--out", str(blocker / "out")])
    assert rc == 2 and str(blocker / "out") in capsys.readouterr().err


def test_that_replay_json_is_strict_json_with_nulls_for_invalid_frames(flight, tmp_path: Path) -> None:
    out, _ = flight
    replay_cmd.run(out / "flight.mcap", tmp_path, quiet=True)
    text = (tmp_path / "replay.json").read_text()
    doc = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    warm = [e for e in doc["estimates"] if not e["valid"]]
    assert warm and all(e["omega_deg_s"] is None and e["reason"] for e in warm)


def test_that_a_video_at_another_frame_rate_needs_and_takes_a_decoder_fitted_for_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    video = tmp_path / "down60.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 60, (60, 66), False)
    for k in range(240):
        w.write(_grating(66, 60, 2.0, 40.0, 60.0, k / 60))
    w.release()
    rc, doc = _replay(video, tmp_path / "r")
    err = capsys.readouterr().err
    assert rc == 2 and doc is None and "avdm-uav fit --frame-rate-hz 60" in err and str(video) in err
    cfg = tmp_path / "avdm_60hz.yaml"
    assert main(["fit", "--frame-rate-hz", "60", "--tau-s", str(1 / 60), "--no-peers", "--quick", "--out", str(cfg)]) == 0
    rc, doc = _replay(video, tmp_path / "r", "--config", str(cfg))
    assert rc == 0 and doc["model"]["frame_rate_hz"] == 60
    assert doc["summary"]["omega_median_deg_s"] == pytest.approx(60.0, rel=0.15)  # a coarse (--quick) fit


def test_that_a_replay_keeps_to_the_vertical_limits_the_flight_took_from_its_autopilot(tmp_path: Path) -> None:
    """A PX4 whose MPC_Z_VEL_MAX_DN (1.0) is below the controller's 1.5: the flight's commands kept
    to it, and its replay, which knows it from the flight's event, reproduces them."""
    text = (CONFIGS / "scenarios" / "gusty_hills.yaml").read_text()
    older_px4 = text.replace("model: ../avdm.yaml", f"model: {CONFIGS / 'avdm.yaml'}").replace(
        "autopilot:", "autopilot:\n  mpc_z_vel_max_dn_m_s: 1.0", 1
    )
    assert older_px4.count("mpc_z_vel_max_dn_m_s: 1.0") == 1 and str(CONFIGS / "avdm.yaml") in older_px4
    scenario = tmp_path / "gusty_older_px4.yaml"
    scenario.write_text(older_px4)
    summary = sitl.run(scenario, tmp_path / "sitl", duration_s=12.0, quiet=True)
    assert summary["vertical_limits_m_s"] == [3.0, 1.0]
    log = read_flight(tmp_path / "sitl" / "flight.mcap")
    assert any(e["text"].startswith("the autopilot limits vertical velocity to 3.0 m/s up, 1.0 m/s down") for e in log.events)
    assert min(c["climb_rate_m_s"] for c in log.commands if c["active"] and c["phase"] == "following") == -1.0
    frames = ReplayFrames("mcap", "flight", [(f.seq, f.t_s, f.frame) for f in log.frames], RATE_HZ, log)
    model, companion, controller, shape = model_from_log(log)
    r = replay(frames, model, companion.detector, companion, shape, controller)
    assert r.controller["identical"] is True and r.controller["compared"] > 1000
    blind = dataclasses.replace(frames, log=dataclasses.replace(log, events=[]))  # the limits' event left out
    r = replay(blind, model, companion.detector, companion, shape, controller)
    # commands beyond -1.0 where the flight kept to it, by at most the clamps' difference (-1.5 against -1.0)
    assert r.controller["identical"] is False and 0.2 < r.controller["max_abs_diff"] <= 0.5 + 1e-12


def test_that_a_30_fps_video_of_fine_ground_is_seen_as_texture(tmp_path: Path) -> None:
    """Gravel filmed at 30 frames/s, 0.5 deg per pixel, moving 100 deg/s: resampled to the
    model's 2 deg per pixel it moves 1.7 pixels a frame, so its grain decorrelates at the same
    pixel within a frame. The companion's texture test reads the frame-to-frame correlation at
    the shift it moved by (before: 0 % valid, every frame no-texture-above-noise)."""
    eye = dataclasses.replace(Eye(180, 160, 0.5, 30.0), imaging=Imaging.BOX)
    frames = texture_frames(Texture(TextureKind.GRAVEL, 100.0, seed=7), eye, 90)
    frames = np.clip(frames + 0.01 * np.random.default_rng(2).standard_normal(frames.shape), 0.0, 1.0)
    video = tmp_path / "gravel30.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 180), False)
    assert w.isOpened()
    for f in frames:
        w.write(np.round(f * 255).astype(np.uint8))
    w.release()
    cfg = tmp_path / "avdm_30hz.yaml"
    assert main(["fit", "--frame-rate-hz", "30", "--tau-s", str(1 / 30), "--no-peers", "--quick", "--out", str(cfg)]) == 0
    rc, doc = _replay(video, tmp_path / "r", "--fov-deg", "90", "--config", str(cfg), "--detector", "avdm-ms")
    assert rc == 0
    s = doc["summary"]
    assert s["valid_fraction"] > 0.8 and set(s["invalid_reasons"]) == {"warming-up"}
    assert s["omega_median_deg_s"] == pytest.approx(100.0, rel=0.2)  # a coarse (--quick) fit: +10 % here
