"""JSON Schemas that Foxglove accepts, and JSON values without nulls that match them.

Foxglove Studio (and Lichtblick before its union-type release) turns a channel's
``jsonschema`` into datatypes with ``parseJsonSchema`` (foxglove/studio,
``packages/mcap-support/src/parseJsonSchema.ts``) and drops the channel if that throws. It
accepts only:

- an object (``"type": "object"``) with ``properties``, at the top and for every nested object;
- property types ``boolean``, ``string`` (plain, or ``contentEncoding: base64`` for bytes),
  ``number``, ``integer``, ``object`` and ``array`` whose ``items`` is one of boolean, plain
  string, number, integer or object;
- no type lists (``["number", "null"]``), no ``null``, no ``oneOf`` except an enum of number
  constants (not used here), no ``anyOf``.

So nothing here may be null. JSON has no NaN or inf either: a field whose value is NaN, inf or
None is left out of the message (``without_nulls``), and readers take a property of the schema
that a message lacks for None (``flightlog.read_flight`` does).

Message definitions are tables of ``Field`` (name, kind, description): the schema and the values
written come from the same table, so a new field is one line. ``RAW_IMAGE`` is Foxglove's own
``foxglove.RawImage``. MAVLink messages get their properties from the message itself
(``mavlink_properties``: pymavlink's field names, C types, array lengths and units, read by duck
typing) or, for a plain dict of fields, from the values (``infer_properties``).

Pure functions: no I/O, no pymavlink import.
"""

from __future__ import annotations

import enum
import operator
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from avdm_uav.jsonsafe import finite_or_none, json_safe

__all__ = [
    "RAW_IMAGE",
    "Field",
    "JsonSchema",
    "Kind",
    "fields_schema",
    "infer_properties",
    "json_object",
    "mavlink_properties",
    "object_schema",
    "values_reader",
    "without_nulls",
]

JsonSchema = dict[str, Any]


class Kind(enum.Enum):
    """A field's JSON Schema type (only those Foxglove's parser accepts)."""

    BOOLEAN = "boolean"
    INTEGER = "integer"
    NUMBER = "number"
    STRING = "string"


@dataclass(frozen=True)
class Field:
    """One property of a message: its schema and the conversion of its value."""

    name: str
    kind: Kind
    description: str

    def property(self) -> JsonSchema:
        return {"type": self.kind.value, "description": self.description}

    def value(self, x: Any) -> bool | int | float | str | None:
        """``x`` as a plain JSON value of this kind; None (the field is left out) where ``x``
        is None, or NaN or infinite for a number."""
        if x is None:
            return None
        if self.kind is Kind.NUMBER:
            return finite_or_none(x)
        if self.kind is Kind.INTEGER:
            return int(x)
        if self.kind is Kind.BOOLEAN:
            return bool(x)
        return str(x)  # a StrEnum gives its value


def values_reader(fields: Sequence[Field]) -> Callable[[Any], tuple]:
    """A function giving the attributes of an object named by ``fields``, in order, with the
    strings (enums) as plain ``str``: a tuple that pickles without the project's types (a
    few microseconds for an estimate and a command). Numbers stay as they are (NaN too): ``json_object`` converts them."""
    get = operator.attrgetter(*(f.name for f in fields))
    strings = tuple(i for i, f in enumerate(fields) if f.kind is Kind.STRING)

    def read(obj: Any) -> tuple:
        values = list(get(obj)) if len(fields) > 1 else [get(obj)]
        for i in strings:
            if values[i] is not None:
                values[i] = str(values[i])
        return tuple(values)

    return read


def json_object(fields: Sequence[Field], values: Iterable[Any]) -> dict[str, Any]:
    """The JSON object of ``values`` (in the order of ``fields``), each as ``Field.value`` makes
    it, without the None ones."""
    out = {}
    for f, x in zip(fields, values, strict=True):
        v = f.value(x)
        if v is not None:
            out[f.name] = v
    return out


def object_schema(title: str, description: str, properties: Mapping[str, JsonSchema]) -> JsonSchema:
    return {"title": title, "description": description, "type": "object", "properties": dict(properties)}


def fields_schema(title: str, description: str, fields: Sequence[Field]) -> JsonSchema:
    return object_schema(title, description, {f.name: f.property() for f in fields})


# Foxglove's foxglove.RawImage, property for property (types, minimum, maximum, contentEncoding):
# schemas/jsonschema/RawImage.json of foxglove/foxglove-sdk (formerly foxglove/schemas), also in
# npm's @foxglove/schemas 2.1.0; Foxglove's docs say to copy the .json files into a project. On
# PyPI, foxglove-schemas-protobuf and -flatbuffer ship the other encodings only. Descriptions shortened.
RAW_IMAGE: dict[str, JsonSchema] = {
    "timestamp": {
        "type": "object",
        "title": "time",
        "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
        "description": "Timestamp of image",
    },
    "frame_id": {"type": "string", "description": "Frame of reference for the image"},
    "width": {"type": "integer", "minimum": 0, "description": "Image width in pixels"},
    "height": {"type": "integer", "minimum": 0, "description": "Image height in pixels"},
    "encoding": {"type": "string", "description": "Encoding of the raw image data"},
    "step": {"type": "integer", "minimum": 0, "description": "Byte length of a single row"},
    "data": {"type": "string", "contentEncoding": "base64", "description": "Raw image data"},
}


# -- values ----------------------------------------------------------------------------------
def without_nulls(value: Any) -> Any:
    """A JSON value (as ``json_safe`` makes it) with no null anywhere: an object leaves out its
    null members; an array with a null element is null as a whole, and so left out by its
    object (a MAVLink array with a NaN, such as an unknown covariance, is absent)."""
    if isinstance(value, dict):
        return {k: v for k, v in ((k, without_nulls(v)) for k, v in value.items()) if v is not None}
    if isinstance(value, list):
        items = [without_nulls(v) for v in value]
        return None if any(v is None for v in items) else items
    return value


# -- MAVLink -----------------------------------------------------------------------------------
_C_TYPES = {
    "char": Kind.STRING,
    "float": Kind.NUMBER,
    "double": Kind.NUMBER,
    **{f"{s}int{n}_t": Kind.INTEGER for s in ("", "u") for n in (8, 16, 32, 64)},
}


def mavlink_properties(msg: Any) -> dict[str, JsonSchema] | None:
    """The properties of a MAVLink message from its own description, as pymavlink gives it:
    ``get_fieldnames()`` (declaration order), ``fieldtypes`` (C types, the same order),
    ``orders`` (each field's index in wire order) and ``array_lengths`` (wire order, 0 for a
    scalar), ``fieldunits_by_name``. A ``char[N]`` is a string, any other array an array of
    integers or numbers. None if the message does not describe itself that way."""
    try:
        names = list(msg.get_fieldnames())
        types = list(msg.fieldtypes)
        orders = list(msg.orders)
        lengths = list(msg.array_lengths)
        units = dict(getattr(msg, "fieldunits_by_name", None) or {})
    except (AttributeError, TypeError):
        return None
    if not (len(names) == len(types) == len(orders) == len(lengths)) or any(t not in _C_TYPES for t in types):
        return None
    out: dict[str, JsonSchema] = {}
    for name, ctype, order in zip(names, types, orders, strict=True):
        n = int(lengths[order])
        kind = _C_TYPES[ctype]
        description = f"{ctype}[{n}]" if n else ctype
        if units.get(name):
            description += f", {units[name]}"
        if n and kind is not Kind.STRING:
            out[name] = {"type": "array", "items": {"type": kind.value}, "description": description}
        else:
            out[name] = {"type": kind.value, "description": description}
    return out


def infer_properties(fields: Mapping[str, Any]) -> dict[str, JsonSchema]:
    """Properties for a dict of fields, from the Python types of its values: bool, int, float
    (also NaN), str, arrays and nested dicts. A field whose type cannot be told (None, an empty
    or mixed array) is not declared."""
    out = {}
    for key, value in fields.items():
        prop = _infer(value)
        if prop is not None:
            out[str(key)] = prop
    return out


def _infer(value: Any) -> JsonSchema | None:
    if value is None:
        return None
    if isinstance(value, bool | np.bool_):
        return {"type": "boolean"}
    if isinstance(value, int | np.integer):
        return {"type": "integer"}
    if isinstance(value, float | np.floating):
        return {"type": "number"}
    if isinstance(value, str):
        return {"type": "string"}
    if isinstance(value, enum.Enum):
        return _infer(value.value)
    if isinstance(value, np.ndarray):
        return _infer(value.tolist())
    if isinstance(value, bytes | bytearray | memoryview):
        return _infer(json_safe(value))  # text, or a list of byte values
    if isinstance(value, Mapping):
        return {"type": "object", "properties": infer_properties(value)}
    if isinstance(value, list | tuple):
        items = [p for p in (_infer(v) for v in value) if p is not None]
        types = {p["type"] for p in items}
        if types == {"integer", "number"}:
            return {"type": "array", "items": {"type": "number"}}
        if len(types) == 1 and types <= {"boolean", "integer", "number", "string"}:
            return {"type": "array", "items": items[0]}
        return None  # empty, nested or mixed: Foxglove has no type for it
    return {"type": "string"}  # json_safe writes str(value)
