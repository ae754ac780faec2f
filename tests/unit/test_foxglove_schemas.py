"""Every channel of a recorded flight as Foxglove reads it: each schema passes the rules of
Foxglove's own JSON Schema parser, and each message matches its schema and holds no null.

``foxglove_problems`` restates ``parseJsonSchema`` (foxglove/studio,
packages/mcap-support/src/parseJsonSchema.ts), which Foxglove Studio and Lichtblick (before its
union-type release) run on every ``jsonschema`` channel, dropping the channel when it throws.
``message_problems`` validates a message against that subset of JSON Schema (jsonschema is not
a dependency of the project)."""

from __future__ import annotations

import base64
import binascii
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from avdm_common.mavwire import MemoryLink, Wire, mav
from avdm_uav.commands import sitl
from avdm_uav.control.config import ControlLaw
from avdm_uav.control.follower import Command, Phase
from avdm_uav.flightlog import COMMAND_FIELDS, ESTIMATE_FIELDS, read_flight
from avdm_uav.flightlog_process import RecorderProcess
from avdm_uav.foxglove_schemas import RAW_IMAGE, infer_properties, mavlink_properties, without_nulls
from avdm_uav.model.estimate import Estimate, Invalid
from tests.conftest import CONFIGS

_SCALARS = ("boolean", "string", "number", "integer")


# -- Foxglove's parser rules ---------------------------------------------------------------------
def foxglove_problems(schema: Any, where: str = "$") -> list[str]:
    """Why Foxglove's parseJsonSchema would reject ``schema`` ([] if it accepts it)."""
    if not isinstance(schema, dict):
        return [f"{where}: a schema is a JSON object, got {schema!r}"]
    if schema.get("type") != "object":
        return [f'{where}: expected "type": "object", got {schema.get("type")!r}']
    properties = schema.get("properties")
    if not isinstance(properties, dict):
        return [f"{where}: an object schema needs properties, got {properties!r}"]
    problems = []
    for name, field in properties.items():
        path = f"{where}.{name}"
        if not isinstance(field, dict):
            problems.append(f"{path}: not a schema: {field!r}")
            continue
        if "anyOf" in field:
            problems.append(f"{path}: anyOf is not supported")
            continue
        if "oneOf" in field:  # Foxglove takes only an enum of number constants; we write none
            problems.append(f"{path}: oneOf is not supported")
            continue
        kind = field.get("type")
        if kind in ("boolean", "number", "integer"):
            continue
        if kind == "string":
            if field.get("contentEncoding") not in (None, "base64"):
                problems.append(f"{path}: unsupported contentEncoding {field['contentEncoding']!r}")
        elif kind == "object":
            problems += foxglove_problems(field, path)
        elif kind == "array":
            items = field.get("items")
            if not isinstance(items, dict):
                problems.append(f"{path}: an array needs an items schema, got {items!r}")
            elif items.get("type") == "object":
                problems += foxglove_problems(items, f"{path}[]")
            elif items.get("type") not in _SCALARS:
                problems.append(f"{path}: unsupported array item type {items.get('type')!r}")
            elif items.get("contentEncoding") is not None:
                problems.append(f"{path}: no contentEncoding for array items")
        else:  # "null", a list of types ("union"), none at all
            problems.append(f"{path}: unsupported type {kind!r}")
    return problems


def message_problems(value: Any, schema: dict, where: str = "$") -> list[str]:
    """Why ``value`` does not match ``schema`` (a schema Foxglove accepts): every member
    declared and of its declared type, numbers finite and within minimum/maximum, no null."""
    kind = schema.get("type")
    if value is None:
        return [f"{where}: null"]
    if kind == "object":
        if not isinstance(value, dict):
            return [f"{where}: expected an object, got {value!r}"]
        problems = []
        for key, member in value.items():
            if key not in schema["properties"]:
                problems.append(f"{where}.{key}: not in the schema")
            else:
                problems += message_problems(member, schema["properties"][key], f"{where}.{key}")
        return problems
    if kind == "array":
        if not isinstance(value, list):
            return [f"{where}: expected an array, got {value!r}"]
        return [p for i, item in enumerate(value) for p in message_problems(item, schema["items"], f"{where}[{i}]")]
    if kind == "boolean":
        return [] if isinstance(value, bool) else [f"{where}: expected a boolean, got {value!r}"]
    if kind == "string":
        if not isinstance(value, str):
            return [f"{where}: expected a string, got {value!r}"]
        if schema.get("contentEncoding") == "base64":
            try:
                base64.b64decode(value, validate=True)
            except binascii.Error:
                return [f"{where}: not base64"]
        return []
    if kind in ("number", "integer"):
        if isinstance(value, bool) or not isinstance(value, int if kind == "integer" else int | float):
            return [f"{where}: expected {kind}, got {value!r}"]
        if not math.isfinite(value):
            return [f"{where}: not finite: {value!r}"]
        if value < schema.get("minimum", -math.inf) or value > schema.get("maximum", math.inf):
            return [f"{where}: {value} out of [{schema.get('minimum')}, {schema.get('maximum')}]"]
        return []
    return [f"{where}: unsupported type {kind!r}"]


def channel_problems(path: Path) -> tuple[dict[str, dict], list[str], dict[str, int]]:
    """Every channel's schema and every message of ``path``, read with the mcap library alone:
    (schemas by topic, problems, messages checked by topic)."""
    problems: list[str] = []
    checked: dict[str, int] = {}
    with path.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        schemas, rejected = {}, set()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json", channel.topic
            schemas[channel.topic] = json.loads(schema.data)
            found = foxglove_problems(schemas[channel.topic])
            problems += [f"{channel.topic} ({schema.name}): {p}" for p in found]
            if found:
                rejected.add(channel.topic)  # Foxglove drops the channel: its messages do not matter
        for _, channel, message in reader.iter_messages():
            if channel.topic in rejected:
                continue
            obj = json.loads(message.data)  # json.loads takes NaN: message_problems rejects it
            problems += [f"{channel.topic} @ {message.log_time}: {p}" for p in message_problems(obj, schemas[channel.topic])]
            checked[channel.topic] = checked.get(channel.topic, 0) + 1
    return schemas, problems, checked


# -- the checker checks ------------------------------------------------------------------------------
def obj(**properties: Any) -> dict:
    return {"type": "object", "properties": properties}


def test_that_the_checker_accepts_foxglove_s_own_raw_image_and_every_supported_type() -> None:
    assert foxglove_problems(obj(**RAW_IMAGE)) == []
    every = obj(b={"type": "boolean"}, s={"type": "string"}, raw={"type": "string", "contentEncoding": "base64"},
                x={"type": "number"}, n={"type": "integer"}, o=obj(y={"type": "number"}), empty=obj(),
                **{f"a_{t}": {"type": "array", "items": {"type": t}} for t in _SCALARS},
                a_obj={"type": "array", "items": obj(z={"type": "integer"})})  # fmt: skip
    assert foxglove_problems(every) == []


@pytest.mark.parametrize(
    ("schema", "problem"),
    [
        (obj(x={"type": ["number", "null"]}), r"\$\.x: unsupported type \['number', 'null'\]"),
        (obj(x={"type": "null"}), r"\$\.x: unsupported type 'null'"),
        ({"type": "object"}, "needs properties"),
        ({"title": "mavlink.HEARTBEAT", "type": "object"}, "needs properties"),
        (obj(o={"type": "object"}), r"\$\.o: an object schema needs properties"),
        ({"properties": {}}, 'expected "type": "object"'),
        (obj(x={"oneOf": [{"type": "number"}, {"type": "null"}]}), "oneOf"),
        (obj(x={"anyOf": [{"type": "number"}, {"type": "string"}]}), "anyOf"),
        (obj(x={"description": "no type"}), "unsupported type None"),
        (obj(a={"type": "array"}), "needs an items schema"),
        (obj(a={"type": "array", "items": {"type": ["number", "null"]}}), "unsupported array item type"),
        (obj(a={"type": "array", "items": {"type": "array", "items": {"type": "number"}}}), "unsupported array item type"),
        (obj(s={"type": "string", "contentEncoding": "hex"}), "contentEncoding"),
    ],
)
def test_that_the_checker_rejects_what_foxglove_s_parser_rejects(schema: dict, problem: str) -> None:
    problems = foxglove_problems(schema)
    assert len(problems) == 1 and re.search(problem, problems[0]), problems


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        ({"x": None}, "null"),
        ({"q": [1.0, None]}, r"q\[1\]: null"),
        ({"x": math.nan}, "not finite"),
        ({"n": 1.5}, "expected integer"),
        ({"n": True}, "expected integer"),
        ({"x": "1"}, "expected number"),
        ({"raw": "not base64!"}, "not base64"),
        ({"extra": 1}, "not in the schema"),
        ({"ts": {"nsec": 10**9}}, "out of"),
    ],
)
def test_that_the_message_validator_rejects_nulls_wrong_types_and_undeclared_members(value: dict, problem: str) -> None:
    schema = obj(x={"type": "number"}, n={"type": "integer"}, q={"type": "array", "items": {"type": "number"}},
                 raw={"type": "string", "contentEncoding": "base64"}, ts=obj(nsec={"type": "integer", "maximum": 999999999}))  # fmt: skip
    problems = message_problems(value, schema)
    assert len(problems) == 1 and re.search(problem, problems[0]), problems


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
    """Everything a flight records, through the recorder process, with NaN wherever it can be."""
    link = MemoryLink(Wire(1, 1), Wire(255, 190))
    for m in (
        mav.MAVLink_heartbeat_message(2, 12, 129, 50593792, 4, 3),
        mav.MAVLink_statustext_message(6, b"PreArm: ready", 0, 0),
        mav.MAVLink_attitude_quaternion_message(10, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, math.nan, [math.nan] * 4),
        mav.MAVLink_home_position_message(473977420, 85455940, 488000, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0),
        mav.MAVLink_distance_sensor_message(0, 0, 65000, 75, 0, 0, 25, 0, 0.0, 0.0, [0.0] * 4, 100),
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
            rec.mavlink_message(msg, 3_000 + i)
        rec.mavlink("GPS_RAW_INT", {"fix_type": 3, "eph": 65535, "alt_ellipsoid": math.nan}, 4_000)  # a plain dict
    assert rec.error is None
    schemas, problems, checked = channel_problems(path)
    assert problems == []
    assert set(checked) == set(schemas) and len(schemas) == 4 + len(received) + 1
    assert "char[50]" in schemas["/mavlink/STATUSTEXT"]["properties"]["text"]["description"]  # from the message itself

    log = read_flight(path)  # what the file leaves out reads back as None
    quaternion = log.mavlink["ATTITUDE_QUATERNION"][0]
    assert quaternion["yawspeed"] is None and quaternion["repr_offset_q"] is None and quaternion["q1"] == 1.0
    assert log.mavlink["GPS_RAW_INT"][0]["alt_ellipsoid"] is None and log.mavlink["HOME_POSITION"][0]["q"] == [1.0, 0.0, 0.0, 0.0]
    assert all(e["omega_deg_s"] is None and e["reason"] == "warming-up" for e in log.estimates[::3])
    assert all(c["thrust_norm"] is None and c["error_deg_s"] is None and c["omega_deg_s"] is None for c in log.commands)
    assert math.isnan(log.frames[5].t_s) and log.events[0]["t_s"] is None


def _frame(seq: int) -> np.ndarray:
    return np.random.default_rng(seq).integers(0, 256, (60, 66), dtype=np.uint8)


@pytest.mark.slow
def test_that_every_channel_of_a_sitl_flight_is_foxglove_clean(tmp_path: Path) -> None:
    """A real (short) SITL flight: frames, estimates, commands, events, every MAVLink message
    type the companion received."""
    sitl.run(CONFIGS / "scenarios" / "flat.yaml", tmp_path, duration_s=2.0, quiet=True)
    schemas, problems, checked = channel_problems(tmp_path / "flight.mcap")
    assert problems == []
    mavlink = [t for t in schemas if t.startswith("/mavlink/")]
    assert len(mavlink) >= 5 and {"/mavlink/HEARTBEAT", "/mavlink/ATTITUDE"} <= set(mavlink)
    assert {"/camera/image", "/avdm/estimate", "/avdm/command", "/avdm/event"} <= set(checked)
    image = schemas["/camera/image"]
    assert image["title"] == "foxglove.RawImage" and {k: image["properties"][k] for k in RAW_IMAGE} == RAW_IMAGE
    assert image["properties"]["timestamp"]["properties"] == {"sec": {"type": "integer", "minimum": 0},
                                                              "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}  # fmt: skip
