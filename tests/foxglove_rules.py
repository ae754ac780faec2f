"""What Foxglove makes of a flight log's channels, restated for the tests (jsonschema is not a
dependency of the project).

``foxglove_problems`` restates ``parseJsonSchema`` (``packages/mcap-support/src/parseJsonSchema.ts``
of foxglove/studio, the same in lichtblick-suite/lichtblick), which Foxglove Studio and Lichtblick
run on every ``jsonschema`` channel, dropping the channel when it throws. Rule for rule:

- the schema (and every nested object) has ``"type": "object"`` and ``properties``;
- a property whose ``oneOf`` is an array is accepted, whatever its ``type``, if every
  alternative has a number ``const`` (an enum; an empty array too: ``every`` is true), and
  rejected otherwise; a ``oneOf`` that is not an array is not looked at;
- otherwise its ``type`` decides: ``boolean``, ``number``, ``integer`` (Foxglove calls it
  ``uint32``, Lichtblick ``float64``; values are not converted), ``string`` with no
  ``contentEncoding`` or ``"base64"`` (a JSON null is neither), ``object`` (recursively),
  ``array`` whose ``items`` is an object of type boolean, number, integer, string (its
  ``contentEncoding`` absent or null) or object (recursively); anything else (``null``, a list
  of types, no ``type``, ``anyOf`` or ``allOf`` without one) throws.

The parser reads nothing else: ``required``, ``minimum``, ``minItems`` and ``anyOf`` beside a
``type`` are left to validators. ``union_problems`` is our own, stricter rule on top: no
``oneOf``, ``anyOf``, ``allOf`` or type lists anywhere, so that each field has one type.

``message_problems`` validates a message against such a schema: every member declared (unless
``extra_ok``) and of its type, ``required`` members present, no null, numbers finite and within
``minimum``/``maximum``, arrays within ``minItems``/``maxItems``, an enum's value one of its
constants, base64 that decodes, and for a ``foxglove.RawImage`` data of exactly ``step`` x
``height`` bytes and a ``step`` of at least ``width`` x the encoding's bytes per pixel.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from avdm_uav.flightlog import FIX_TOPIC, POSE_TOPIC
from avdm_uav.foxglove_schemas import RAW_IMAGE

OFFICIAL_DIR = Path(__file__).parent / "unit" / "data" / "foxglove_jsonschema"  # npm @foxglove/schemas 2.1.0 (MIT)
OFFICIAL = {name: json.loads((OFFICIAL_DIR / f"{name}.json").read_text())
            for name in ("RawImage", "CompressedImage", "LocationFix", "PoseInFrame")}  # fmt: skip
SCALARS = ("boolean", "string", "number", "integer")
BYTES_PER_PIXEL = {
    "mono8": 1,
    "8UC1": 1,
    "mono16": 2,
    "16UC1": 2,
    "rgb8": 3,
    "bgr8": 3,
    "8UC3": 3,
    "rgba8": 4,
    "bgra8": 4,
    "32FC1": 4,
}  # fmt: skip  (RawImage.json's data description)


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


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
        if isinstance(field.get("oneOf"), list):
            if not all(isinstance(a, dict) and _is_number(a.get("const")) for a in field["oneOf"]):
                problems.append(f"{path}: oneOf alternatives must have number values")
            continue
        kind = field.get("type")
        if kind in ("boolean", "number", "integer"):
            continue
        if kind == "string":
            if "contentEncoding" in field and field["contentEncoding"] != "base64":
                problems.append(f"{path}: unsupported contentEncoding {field['contentEncoding']!r}")
        elif kind == "object":
            problems += foxglove_problems(field, path)
        elif kind == "array":
            items = field.get("items")
            if not isinstance(items, dict):
                problems.append(f"{path}: an array needs an items schema, got {items!r}")
            elif items.get("type") == "object":
                problems += foxglove_problems(items, f"{path}[]")
            elif items.get("type") not in SCALARS:
                problems.append(f"{path}: unsupported array item type {items.get('type')!r}")
            elif items.get("type") == "string" and items.get("contentEncoding") is not None:
                problems.append(f"{path}: no contentEncoding for array items")
        else:  # "null", a list of types ("union"), none at all
            problems.append(f"{path}: unsupported type {kind!r}")
    return problems


def union_problems(schema: Any, where: str = "$") -> list[str]:
    """Our own rule: one type per field, nowhere a union (oneOf, anyOf, allOf, type lists)."""
    if isinstance(schema, list):
        return [p for i, s in enumerate(schema) for p in union_problems(s, f"{where}[{i}]")]
    if not isinstance(schema, dict):
        return []
    problems = [f"{where}: {key}" for key in ("oneOf", "anyOf", "allOf") if key in schema]
    if isinstance(schema.get("type"), list):
        problems.append(f"{where}: a list of types {schema['type']!r}")
    for key in ("properties",):
        for name, sub in (schema.get(key) or {}).items():
            problems += union_problems(sub, f"{where}.{name}")
    if "items" in schema:
        problems += union_problems(schema["items"], f"{where}[]")
    return problems


def message_problems(value: Any, schema: dict, where: str = "$", extra_ok: bool = False) -> list[str]:
    """Why ``value`` does not match ``schema`` (one Foxglove accepts); [] if it does."""
    if value is None:
        return [f"{where}: null"]
    if isinstance(schema.get("oneOf"), list):
        consts = [a["const"] for a in schema["oneOf"]]
        ok = _is_number(value) and value in consts
        return [] if ok else [f"{where}: {value!r} is none of the enum's values {consts}"]
    kind = schema.get("type")
    if kind == "object":
        if not isinstance(value, dict):
            return [f"{where}: expected an object, got {value!r}"]
        problems = [f"{where}.{key}: required, missing" for key in schema.get("required", []) if key not in value]
        for key, member in value.items():
            if key in schema["properties"]:
                problems += message_problems(member, schema["properties"][key], f"{where}.{key}", extra_ok)
            elif not extra_ok:
                problems.append(f"{where}.{key}: not in the schema")
        if schema.get("title") == "foxglove.RawImage" and not problems:
            problems += raw_image_problems(value, where)
        return problems
    if kind == "array":
        if not isinstance(value, list):
            return [f"{where}: expected an array, got {value!r}"]
        if not schema.get("minItems", 0) <= len(value) <= schema.get("maxItems", math.inf):
            return [f"{where}: {len(value)} items, not in [{schema.get('minItems')}, {schema.get('maxItems')}]"]
        return [p for i, item in enumerate(value) for p in message_problems(item, schema["items"], f"{where}[{i}]", extra_ok)]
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
        if not (isinstance(value, int) if kind == "integer" else _is_number(value)) or isinstance(value, bool):
            return [f"{where}: expected {kind}, got {value!r}"]
        if not math.isfinite(value):
            return [f"{where}: not finite: {value!r}"]
        if value < schema.get("minimum", -math.inf) or value > schema.get("maximum", math.inf):
            return [f"{where}: {value} out of [{schema.get('minimum')}, {schema.get('maximum')}]"]
        return []
    return [f"{where}: unsupported type {kind!r}"]


def raw_image_problems(image: dict, where: str = "$") -> list[str]:
    """What Foxglove's Image panel could not draw: data of other than step x height bytes, a
    step shorter than a row, an encoding it does not know (of those listed here)."""
    per_pixel = BYTES_PER_PIXEL.get(image["encoding"])
    if per_pixel is None:
        return [f"{where}.encoding: {image['encoding']!r} is none of {sorted(BYTES_PER_PIXEL)}"]
    problems = []
    if image["step"] < image["width"] * per_pixel:
        problems.append(f"{where}.step: {image['step']} bytes, less than {image['width']} pixels of {per_pixel} bytes")
    n = len(base64.b64decode(image["data"], validate=True))
    if n != image["step"] * image["height"]:
        problems.append(f"{where}.data: {n} bytes, not step x height = {image['step'] * image['height']}")
    return problems


def channel_problems(path: Path) -> tuple[dict[str, dict], list[str], dict[str, int], dict[str, list[dict]]]:
    """Every channel's schema and every message of ``path``, read with the mcap library alone:
    (schemas by topic, problems, messages checked by topic, messages by topic)."""
    problems: list[str] = []
    checked: dict[str, int] = {}
    messages: dict[str, list[dict]] = {}
    with path.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        schemas, rejected = {}, set()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json", channel.topic
            schemas[channel.topic] = json.loads(schema.data)
            found = foxglove_problems(schemas[channel.topic]) + union_problems(schemas[channel.topic])
            problems += [f"{channel.topic} ({schema.name}): {p}" for p in found]
            if schemas[channel.topic].get("title") != schema.name:
                problems.append(f"{channel.topic}: schema {schema.name!r} titled {schemas[channel.topic].get('title')!r}")
            if found:
                rejected.add(channel.topic)  # Foxglove drops the channel: its messages do not matter
        for _, channel, message in reader.iter_messages():
            if channel.topic in rejected:
                continue
            obj = json.loads(message.data)  # json.loads takes NaN: message_problems rejects it
            problems += [f"{channel.topic} @ {message.log_time}: {p}" for p in message_problems(obj, schemas[channel.topic])]
            checked[channel.topic] = checked.get(channel.topic, 0) + 1
            messages.setdefault(channel.topic, []).append(obj)
    return schemas, problems, checked, messages


def check_flight_log(path: Path, duration_s: float) -> None:
    """A flight's log as Foxglove reads it, its track as Foxglove's panels would show it."""
    schemas, problems, checked, messages = channel_problems(path)
    assert problems == []
    mavlink = [t for t in schemas if t.startswith("/mavlink/")]
    assert len(mavlink) >= 5 and {"/mavlink/HEARTBEAT", "/mavlink/ATTITUDE", "/mavlink/GLOBAL_POSITION_INT"} <= set(mavlink)
    assert {"/camera/image", "/avdm/estimate", "/avdm/command", "/avdm/event", FIX_TOPIC, POSE_TOPIC} <= set(checked)
    image = schemas["/camera/image"]
    assert (
        image["title"] == "foxglove.RawImage"
        and {k: image["properties"][k] for k in RAW_IMAGE["properties"]} == RAW_IMAGE["properties"]
    )
    assert image["required"] == OFFICIAL["RawImage"]["required"]
    assert all(message_problems(m, OFFICIAL["RawImage"], extra_ok=True) == [] for m in messages["/camera/image"][:50])

    fixes, poses = messages[FIX_TOPIC], messages[POSE_TOPIC]
    assert len(fixes) == len(messages["/mavlink/GLOBAL_POSITION_INT"]) >= 5 * duration_s  # 10 Hz in the simulator
    assert len(poses) >= len(messages["/mavlink/LOCAL_POSITION_NED"]) - 1 >= 10 * duration_s
    assert all(message_problems(m, OFFICIAL["LocationFix"]) == [] for m in fixes)
    assert all(message_problems(m, OFFICIAL["PoseInFrame"]) == [] for m in poses)
    # the two channels come from different messages (position, attitude) but tell the same flight:
    # each fix against the poses interpolated to its log time (the messages' receipt times: within
    # a frame or two of each other in real time, hence the tolerance of 20 ms of travel)
    pose_t_s = np.array([p["timestamp"]["sec"] + p["timestamp"]["nsec"] / 1e9 for p in poses])
    pose_north_m = np.array([p["pose"]["position"]["y"] for p in poses])  # ENU: north is +y
    pose_up_m = np.array([p["pose"]["position"]["z"] for p in poses])
    for f in fixes:
        t_s = f["timestamp"]["sec"] + f["timestamp"]["nsec"] / 1e9
        north_m = (f["latitude"] - fixes[0]["latitude"]) * math.pi / 180 * 6_371_000
        up_m = f["altitude"] - fixes[0]["altitude"]
        t0_s = fixes[0]["timestamp"]["sec"] + fixes[0]["timestamp"]["nsec"] / 1e9
        tolerance_m = 0.02 + 0.02 * math.hypot(f["velocity"]["x"], f["velocity"]["y"], f["velocity"]["z"])
        pose_north = np.interp(t_s, pose_t_s, pose_north_m) - np.interp(t0_s, pose_t_s, pose_north_m)
        assert pose_north == pytest.approx(north_m, abs=tolerance_m)
        assert np.interp(t_s, pose_t_s, pose_up_m) - np.interp(t0_s, pose_t_s, pose_up_m) == pytest.approx(up_m, abs=tolerance_m)
        if "heading" in f:
            q = poses[int(np.argmin(np.abs(pose_t_s - t_s)))]["pose"]["orientation"]
            yaw_enu_rad = math.atan2(2 * (q["w"] * q["z"] + q["x"] * q["y"]), 1 - 2 * (q["y"] ** 2 + q["z"] ** 2))
            assert math.cos(yaw_enu_rad - (math.pi / 2 - f["heading"])) > math.cos(math.radians(5))  # ENU yaw = 90 deg - heading
