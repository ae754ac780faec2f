"""Every channel of a recorded flight as Foxglove reads it: each schema passes the rules of
Foxglove's own JSON Schema parser (``tests/foxglove_rules.py`` restates them), Foxglove's
message schemas are the official ones (derived from the protobuf definitions, compared with
Foxglove's published JSON schemas in ``tests/unit/data/foxglove_jsonschema``), and each message
matches its schema, holds no null and, for the track, the official schema as well."""

from __future__ import annotations

import base64
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.Odometry_pb2 import Odometry
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from avdm_common.mavwire import MemoryLink, Wire, mav
from avdm_uav.commands import sitl
from avdm_uav.control.config import ControlLaw
from avdm_uav.control.follower import Command, Phase
from avdm_uav.flightlog import COMMAND_FIELDS, ESTIMATE_FIELDS, FIX_TOPIC, POSE_TOPIC, read_flight
from avdm_uav.flightlog_process import RecorderProcess
from avdm_uav.flighttrack import POSE_FRAME_ID, enu_flu_quaternion, location_fix, pose_in_frame
from avdm_uav.foxglove_schemas import (
    COMPRESSED_IMAGE,
    LOCATION_FIX,
    POSE_IN_FRAME,
    RAW_IMAGE,
    foxglove_schema,
    infer_properties,
    mavlink_properties,
    without_nulls,
)
from avdm_uav.model.estimate import Estimate, Invalid
from tests.conftest import CONFIGS
from tests.foxglove_rules import (
    OFFICIAL,
    SCALARS,
    channel_problems,
    check_flight_log,
    foxglove_problems,
    message_problems,
    union_problems,
)

DERIVED = {"RawImage": RAW_IMAGE, "CompressedImage": COMPRESSED_IMAGE, "LocationFix": LOCATION_FIX, "PoseInFrame": POSE_IN_FRAME}


# -- the checker checks ------------------------------------------------------------------------------
def obj(**properties: Any) -> dict:
    return {"type": "object", "properties": properties}


def test_that_the_checker_accepts_foxglove_s_own_schemas_and_every_supported_type() -> None:
    for name, schema in [*OFFICIAL.items(), *DERIVED.items()]:  # the published LocationFix has a oneOf enum
        assert foxglove_problems(schema) == [], name
    every = obj(b={"type": "boolean"}, s={"type": "string"}, raw={"type": "string", "contentEncoding": "base64"},
                x={"type": "number"}, n={"type": "integer"}, o=obj(y={"type": "number"}), empty=obj(),
                **{f"a_{t}": {"type": "array", "items": {"type": t}} for t in SCALARS},
                a_obj={"type": "array", "items": obj(z={"type": "integer"})},
                a_null_encoding={"type": "array", "items": {"type": "string", "contentEncoding": None}},
                enum={"oneOf": [{"title": "A", "const": 0}, {"title": "B", "const": 1.5}]}, no_alternatives={"oneOf": []},
                enum_typed={"type": "integer", "oneOf": [{"const": 2}]}, not_a_list={"type": "number", "oneOf": "x"},
                any_typed={"type": "number", "anyOf": [{"type": "string"}]})  # fmt: skip
    assert foxglove_problems(every) == []  # what the parser takes; our own rule refuses the unions:
    assert union_problems(every) == ["$.enum: oneOf", "$.no_alternatives: oneOf", "$.enum_typed: oneOf",
                                     "$.not_a_list: oneOf", "$.any_typed: anyOf"]  # fmt: skip


@pytest.mark.parametrize(
    ("schema", "problem"),
    [
        (obj(x={"type": ["number", "null"]}), r"\$\.x: unsupported type \['number', 'null'\]"),
        (obj(x={"type": "null"}), r"\$\.x: unsupported type 'null'"),
        ({"type": "object"}, "needs properties"),
        ({"title": "mavlink.HEARTBEAT", "type": "object"}, "needs properties"),
        (obj(o={"type": "object"}), r"\$\.o: an object schema needs properties"),
        ({"properties": {}}, 'expected "type": "object"'),
        (obj(x={"oneOf": [{"type": "number"}, {"type": "null"}]}), "oneOf alternatives must have number values"),
        (obj(x={"type": "integer", "oneOf": [{"const": 0}, {"const": "one"}]}), "oneOf alternatives"),
        (obj(x={"oneOf": [{"const": True}]}), "oneOf alternatives"),  # a boolean is not a number to JavaScript
        (obj(x={"anyOf": [{"type": "number"}, {"type": "string"}]}), "unsupported type None"),
        (obj(x={"description": "no type"}), "unsupported type None"),
        (obj(x=3), "not a schema"),
        (obj(a={"type": "array"}), "needs an items schema"),
        (obj(a={"type": "array", "items": [{"type": "number"}]}), "needs an items schema"),
        (obj(a={"type": "array", "items": {"type": ["number", "null"]}}), "unsupported array item type"),
        (obj(a={"type": "array", "items": {"type": "array", "items": {"type": "number"}}}), "unsupported array item type"),
        (obj(a={"type": "array", "items": {"type": "string", "contentEncoding": "base64"}}), "no contentEncoding"),
        (obj(a={"type": "array", "items": obj(o={"type": "object"})}), r"\$\.a\[\]\.o: an object schema needs properties"),
        (obj(s={"type": "string", "contentEncoding": "hex"}), "contentEncoding 'hex'"),
        (obj(s={"type": "string", "contentEncoding": None}), "contentEncoding None"),  # JSON null is not undefined
    ],
)
def test_that_the_checker_rejects_what_foxglove_s_parser_rejects(schema: dict, problem: str) -> None:
    problems = foxglove_problems(schema)
    assert len(problems) == 1 and re.search(problem, problems[0]), problems


_VALIDATED = obj(x={"type": "number"}, n={"type": "integer"}, q={"type": "array", "items": {"type": "number"}},
                 raw={"type": "string", "contentEncoding": "base64"}, ts=obj(nsec={"type": "integer", "maximum": 999999999}),
                 nine={"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9},
                 kind={"oneOf": [{"const": 0}, {"const": 3}]}) | {"required": ["n"]}  # fmt: skip


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        ({"n": 1, "x": None}, "null"),
        ({"n": 1, "q": [1.0, None]}, r"q\[1\]: null"),
        ({"n": 1, "x": math.nan}, "not finite"),
        ({"n": 1.5}, "expected integer"),
        ({"n": True}, "expected integer"),
        ({"n": 1, "x": "1"}, "expected number"),
        ({"n": 1, "raw": "not base64!"}, "not base64"),
        ({"n": 1, "extra": 1}, "not in the schema"),
        ({"n": 1, "ts": {"nsec": 10**9}}, "out of"),
        ({"x": 1.0}, r"\$\.n: required, missing"),
        ({"n": 1, "nine": [0.0] * 8}, "8 items, not in"),
        ({"n": 1, "kind": 2}, "none of the enum's values"),
    ],
)
def test_that_the_message_validator_rejects_nulls_wrong_types_and_undeclared_or_missing_members(
    value: dict, problem: str
) -> None:
    problems = message_problems(value, _VALIDATED)
    assert len(problems) == 1 and re.search(problem, problems[0]), problems
    assert message_problems({"n": 1, "nine": [0.0] * 9, "kind": 3, "raw": "AAEC"}, _VALIDATED) == []


def _image(rows: int, cols: int, step: int, nbytes: int, encoding: str = "mono8") -> dict:
    return {"timestamp": {"sec": 1, "nsec": 2}, "frame_id": "camera", "width": cols, "height": rows, "encoding": encoding,
            "step": step, "data": base64.b64encode(bytes(nbytes)).decode()}  # fmt: skip


@pytest.mark.parametrize(
    ("image", "problem"),
    [
        (_image(60, 66, 66, 60 * 66 - 1), r"data: 3959 bytes, not step x height = 3960"),
        (_image(60, 66, 70, 60 * 66), "not step x height"),
        (_image(60, 66, 65, 60 * 65), "less than 66 pixels of 1 bytes"),
        (_image(2, 4, 4, 8, "rgb8"), "less than 4 pixels of 3 bytes"),
        (_image(2, 4, 4, 8, "yuv9"), "none of"),
    ],
)
def test_that_a_raw_image_needs_data_of_step_times_height_bytes(image: dict, problem: str) -> None:
    for schema in (OFFICIAL["RawImage"], RAW_IMAGE):
        problems = message_problems(image, schema)
        assert len(problems) == 1 and re.search(problem, problems[0]), problems
    assert message_problems(_image(60, 66, 66, 3960), RAW_IMAGE) == message_problems(_image(3, 4, 6, 18), RAW_IMAGE) == []
    assert message_problems(_image(2, 4, 12, 24, "rgb8"), OFFICIAL["RawImage"]) == []
    missing = _image(1, 1, 1, 1)
    del missing["step"]
    assert message_problems(missing, OFFICIAL["RawImage"]) == ["$.step: required, missing"]


# -- Foxglove's own schemas, from the protobuf definitions ---------------------------------------------
def _published(schema: Any) -> Any:
    """A published JSON schema as ``foxglove_schema`` derives it: no descriptions, an enum
    (``oneOf`` of constants) an integer within their range."""
    if isinstance(schema, list):
        return [_published(s) for s in schema]
    if not isinstance(schema, dict):
        return schema
    if "oneOf" in schema:
        consts = [a["const"] for a in schema["oneOf"]]
        return {"type": "integer", "minimum": min(consts), "maximum": max(consts)}
    return {k: _published(v) for k, v in schema.items() if k not in ("description", "$comment")}


def _without_descriptions(schema: Any) -> Any:
    if isinstance(schema, dict):
        return {k: _without_descriptions(v) for k, v in schema.items() if k != "description"}
    return [_without_descriptions(s) for s in schema] if isinstance(schema, list) else schema


@pytest.mark.parametrize("name", sorted(OFFICIAL))
def test_that_the_derived_schemas_are_foxglove_s_published_ones(name: str) -> None:
    assert _without_descriptions(DERIVED[name]) == _published(OFFICIAL[name])


def test_that_the_derived_raw_image_is_the_published_one_but_for_descriptions() -> None:
    published = {k: v for k, v in OFFICIAL["RawImage"].items() if k not in ("description", "$comment")}
    published["properties"] = {k: {a: b for a, b in v.items() if a != "description"} for k, v in published["properties"].items()}
    assert published == RAW_IMAGE
    assert RAW_IMAGE["properties"]["data"] == {"type": "string", "contentEncoding": "base64"}
    assert RAW_IMAGE["properties"]["timestamp"] == {"type": "object", "title": "time", "properties": {
        "sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}  # fmt: skip


def test_that_the_derivation_follows_nesting_repetition_enums_and_its_two_arguments() -> None:
    fix = LOCATION_FIX["properties"]
    assert fix["velocity"] == {"title": "foxglove.Vector3", "type": "object", "required": ["x", "y", "z"],
                               "properties": {k: {"type": "number"} for k in "xyz"}}  # fmt: skip
    assert fix["metadata"]["items"]["title"] == "foxglove.KeyValuePair" and fix["metadata"]["type"] == "array"
    assert fix["position_covariance_type"]["description"].endswith("0 UNKNOWN, 1 APPROXIMATED, 2 DIAGONAL_KNOWN, 3 KNOWN")
    assert "heading" not in LOCATION_FIX["required"] and "metadata" not in LOCATION_FIX["required"]
    assert "metadata" in foxglove_schema(LocationFix)["required"]  # protobuf alone cannot say it is optional
    odometry = foxglove_schema(Odometry, lengths={"pose_covariance": 36})
    assert (
        odometry["properties"]["pose_covariance"]["minItems"] == 36
        and "minItems" not in odometry["properties"]["velocity_covariance"]
    )
    scene = foxglove_schema(SceneUpdate)["properties"]["entities"]["items"]["properties"]
    assert scene["lifetime"] == {"type": "object", "title": "duration",
                                 "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}  # fmt: skip
    with pytest.raises(ValueError, match=r"foxglove\.LocationFix has no field colour"):
        foxglove_schema(LocationFix, optional=("colour",))


# -- the track -------------------------------------------------------------------------------------------------
def test_that_a_global_position_int_becomes_an_official_location_fix() -> None:
    gpi = {"time_boot_ms": 1000, "lat": 473977420, "lon": 85455940, "alt": 489250, "relative_alt": 1250, "vx": 300, "vy": -40,
           "vz": -25, "hdg": 9000}  # fmt: skip
    fix = location_fix(gpi, 3_000_000_123)
    assert fix is not None and message_problems(fix, OFFICIAL["LocationFix"]) == message_problems(fix, LOCATION_FIX) == []
    assert (fix["latitude"], fix["longitude"], fix["altitude"]) == (47.397742, 8.545594, 489.25)
    assert fix["timestamp"] == {"sec": 3, "nsec": 123} and fix["frame_id"] == "vehicle"
    assert fix["position_covariance"] == [0.0] * 9 and fix["position_covariance_type"] == 0  # UNKNOWN
    assert fix["heading"] == pytest.approx(math.pi / 2)  # east, clockwise from north
    assert fix["velocity"] == {"x": -0.4, "y": 3.0, "z": 0.25}  # ENU: east, north, up
    unknown = location_fix(gpi | {"hdg": 65535}, 0)
    assert unknown is not None and "heading" not in unknown
    assert location_fix(gpi | {"lat": 0, "lon": 0}, 0) is None  # no fix yet (ArduPilot sends zeros)
    assert location_fix(gpi | {"lat": 91 * 10**7}, 0) is None and location_fix({"lat": 1}, 0) is None


def test_that_the_pose_is_the_body_flu_in_enu() -> None:
    local = {"x": 10.0, "y": -2.0, "z": -1.5, "vx": 3.0, "vy": 0.0, "vz": 0.0}
    assert pose_in_frame(local, None, 0) is None  # no attitude yet
    assert pose_in_frame(local, {"roll": math.nan, "pitch": 0.0, "yaw": 0.0}, 0) is None
    pose = pose_in_frame(local, {"roll": 0.0, "pitch": 0.0, "yaw": 0.0}, 5)
    assert pose is not None and message_problems(pose, OFFICIAL["PoseInFrame"]) == message_problems(pose, POSE_IN_FRAME) == []
    assert pose["frame_id"] == POSE_FRAME_ID and pose["pose"]["position"] == {"x": -2.0, "y": 10.0, "z": 1.5}
    q = pose["pose"]["orientation"]  # heading north, level: FLU's x along ENU's +y, 90 deg about z
    assert (q["w"], q["x"], q["y"], q["z"]) == pytest.approx((math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)))
    rng = np.random.default_rng(1)
    swap = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]])  # NED -> ENU
    flip = np.diag([1, -1, -1])  # FLU -> FRD
    for roll, pitch, yaw in rng.uniform(-3.0, 3.0, (20, 3)):
        expected = swap @ _ned_frd(roll, pitch, yaw) @ flip
        assert np.allclose(_matrix(*enu_flu_quaternion(roll, pitch, yaw)), expected, atol=1e-12)


def _ned_frd(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The aerospace rotation matrix Rz(yaw) Ry(pitch) Rx(roll): body FRD to NED."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    assert w >= 0 and math.isclose(w * w + x * x + y * y + z * z, 1.0)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])  # fmt: skip


# -- the project's schemas ---------------------------------------------------------------------------
def test_that_inferred_and_described_mavlink_properties_agree_for_real_pymavlink_messages() -> None:
    messages = [
        mav.MAVLink_heartbeat_message(2, 12, 129, 50593792, 4, 3),
        mav.MAVLink_statustext_message(6, b"PreArm: ready", 0, 0),
        mav.MAVLink_param_value_message(b"MPC_Z_VEL_MAX_UP", 3.0, 9, 1000, 5),
        mav.MAVLink_autopilot_version_message(1, 2, 3, 4, 5, [1] * 8, [2] * 8, [3] * 8, 6, 7, 8, [9] * 18),
        mav.MAVLink_attitude_quaternion_message(10, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3, [math.nan] * 4),
    ]
    link = MemoryLink(Wire(1, 1), Wire(255, 190))
    for m in messages:
        link.a.send(m)
    received = link.b.poll()
    assert [m.get_type() for m in received] == [m.get_type() for m in messages]
    for msg in received:
        described = mavlink_properties(msg)
        assert described is not None and foxglove_problems(obj(**described)) == []
        fields = msg.to_dict()
        fields.pop("mavpackettype")
        inferred = infer_properties(fields)
        assert list(described) == list(fields) == list(inferred), msg.get_type()
        for name in fields:
            assert described[name]["type"] == inferred[name]["type"], (msg.get_type(), name)
            assert described[name].get("items") == inferred[name].get("items"), (msg.get_type(), name)
    by_type = {m.get_type(): mavlink_properties(m) for m in received}
    assert by_type["STATUSTEXT"]["text"] == {"type": "string", "description": "char[50]"}
    assert by_type["AUTOPILOT_VERSION"]["uid2"] == {"type": "array", "items": {"type": "integer"}, "description": "uint8_t[18]"}
    assert by_type["ATTITUDE_QUATERNION"]["rollspeed"] == {"type": "number", "description": "float, rad/s"}
    assert mavlink_properties({"not": "a message"}) is None


def test_that_without_nulls_leaves_out_null_members_and_arrays_that_hold_one() -> None:
    assert without_nulls({"a": None, "b": [1.0, None], "c": {"d": None, "e": 1}, "f": [1, 2], "g": ""}) == {
        "c": {"e": 1}, "f": [1, 2], "g": ""}  # fmt: skip


def test_that_estimate_and_command_fields_are_attributes_of_what_the_flight_records() -> None:
    est = Estimate.invalid(Invalid.LOW_CONTRAST, 3)
    cmd = Command(0.0, ControlLaw.CLIMB_RATE, 0.0, math.nan, Phase.HOLDING, math.nan, math.nan, math.nan, None)
    assert all(hasattr(est, f.name) for f in ESTIMATE_FIELDS) and all(hasattr(cmd, f.name) for f in COMMAND_FIELDS)


def test_that_a_recorder_process_flight_with_real_mavlink_is_foxglove_clean(tmp_path: Path) -> None:
    """Everything a flight records, through the recorder process, with NaN wherever it can be,
    and the track made from the telemetry: every message valid, the track's by Foxglove's
    published schemas too."""
    link = MemoryLink(Wire(1, 1), Wire(255, 190))
    for m in (
        mav.MAVLink_heartbeat_message(2, 12, 129, 50593792, 4, 3),
        mav.MAVLink_statustext_message(6, b"PreArm: ready", 0, 0),
        mav.MAVLink_attitude_quaternion_message(10, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, math.nan, [math.nan] * 4),
        mav.MAVLink_home_position_message(473977420, 85455940, 488000, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0),
        mav.MAVLink_distance_sensor_message(0, 0, 65000, 75, 0, 0, 25, 0, 0.0, 0.0, [0.0] * 4, 100),
        mav.MAVLink_global_position_int_message(10, 0, 0, 0, 0, 0, 0, 0, 65535),  # no fix yet: no LocationFix
        mav.MAVLink_local_position_ned_message(10, 0.0, 0.0, -0.2, 0.0, 0.0, 0.0),  # no attitude yet: no pose
        mav.MAVLink_attitude_message(20, 0.0, 0.05, math.pi / 2, 0.0, 0.0, 0.0),  # heading east
        mav.MAVLink_global_position_int_message(30, 473977420, 85455940, 489000, 1000, 300, 0, 0, 9000),
        mav.MAVLink_local_position_ned_message(30, 1.0, 2.0, -1.0, 3.0, 0.0, 0.0),
        mav.MAVLink_global_position_int_message(40, 473977430, 85455980, 489100, 1100, 300, 0, -10, 9000),
    ):
        link.a.send(m)
    received = link.b.poll()
    path = tmp_path / "flight.mcap"
    with RecorderProcess(path, {"scenario": "foxglove"}, start_log_time_ns=1_000) as rec:
        rec.event(math.nan, "offboard active", 1_000)
        for seq in range(20):
            est = Estimate(200.0 + seq, True, None, 0.5, 19.0, 1e-3, seq * 0.005, seq)
            if seq % 3 == 0:
                est = Estimate.invalid(Invalid.WARMING_UP, seq, seq * 0.005)
            cmd = Command(seq * 0.005, ControlLaw.CLIMB_RATE, 0.1, math.nan, Phase.FOLLOWING, math.nan, 210.0, math.inf,
                          None if seq % 2 else "low-contrast")  # fmt: skip
            rec.frame(seq, math.nan if seq == 5 else seq * 0.005, _frame(seq), est, cmd, seq % 4 == 0, 2_000 + seq)
        for i, msg in enumerate(received):
            rec.mavlink_message(msg, 3_000_000_000 + i)
        rec.mavlink("GPS_RAW_INT", {"fix_type": 3, "eph": 65535, "alt_ellipsoid": math.nan}, 4_000_000_000)  # a plain dict
    assert rec.error is None and rec.status()["ok"] and rec.status()["messages_not_recorded"] == 0  # the track is extra
    schemas, problems, checked, messages = channel_problems(path)
    assert problems == []
    types = {m.get_type() for m in received}
    assert set(checked) == set(schemas) and len(schemas) == 4 + len(types) + 1 + 2
    assert "char[50]" in schemas["/mavlink/STATUSTEXT"]["properties"]["text"]["description"]  # from the message itself
    assert (
        schemas[FIX_TOPIC]["properties"] == LOCATION_FIX["properties"] and schemas[POSE_TOPIC]["title"] == "foxglove.PoseInFrame"
    )
    fixes, poses = messages[FIX_TOPIC], messages[POSE_TOPIC]
    assert len(fixes) == 2 and len(poses) == 1
    assert all(message_problems(m, OFFICIAL["LocationFix"]) == [] for m in fixes)
    assert message_problems(poses[0], OFFICIAL["PoseInFrame"]) == []
    assert fixes[0]["timestamp"] == {"sec": 3, "nsec": 8} and fixes[1]["latitude"] == 47.397743
    assert poses[0]["pose"]["position"] == {"x": 2.0, "y": 1.0, "z": 1.0}
    yaw_enu_rad = 2 * math.atan2(poses[0]["pose"]["orientation"]["z"], poses[0]["pose"]["orientation"]["w"])
    assert yaw_enu_rad == pytest.approx(0.0, abs=0.01)  # heading east is ENU's +x (pitch aside)

    log = read_flight(path)  # what the file leaves out reads back as None
    quaternion = log.mavlink["ATTITUDE_QUATERNION"][0]
    assert quaternion["yawspeed"] is None and quaternion["repr_offset_q"] is None and quaternion["q1"] == 1.0
    assert log.mavlink["GPS_RAW_INT"][0]["alt_ellipsoid"] is None and log.mavlink["HOME_POSITION"][0]["q"] == [1.0, 0.0, 0.0, 0.0]
    assert all(e["omega_deg_s"] is None and e["reason"] == "warming-up" for e in log.estimates[::3])
    assert all(c["thrust_norm"] is None and c["error_deg_s"] is None and c["omega_deg_s"] is None for c in log.commands)
    assert math.isnan(log.frames[5].t_s) and log.events[0]["t_s"] is None
    assert [f["latitude"] for f in log.fixes] == [47.397742, 47.397743] and len(log.poses) == 1
    assert log.fixes[0]["heading"] == pytest.approx(math.pi / 2) and log.fixes[0]["log_time_ns"] == 3_000_000_008
    assert log.schemas[FIX_TOPIC] == "foxglove.LocationFix" and log.counts[POSE_TOPIC] == 1


def _frame(seq: int) -> np.ndarray:
    return np.random.default_rng(seq).integers(0, 256, (60, 66), dtype=np.uint8)


@pytest.mark.slow
def test_that_every_channel_of_a_sitl_flight_is_foxglove_clean(tmp_path: Path) -> None:
    """A real (short) SITL flight: frames, estimates, commands, events, every MAVLink message
    type the companion received, and the track (a fix for each GLOBAL_POSITION_INT, a pose
    for each LOCAL_POSITION_NED), which agrees with itself and with the telemetry."""
    sitl.run(CONFIGS / "scenarios" / "flat.yaml", tmp_path, duration_s=2.0, quiet=True)
    check_flight_log(tmp_path / "flight.mcap", duration_s=2.0)
