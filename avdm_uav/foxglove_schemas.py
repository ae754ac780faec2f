"""JSON Schemas that Foxglove accepts, Foxglove's own ones derived from its definitions, and
JSON values without nulls that match them.

Foxglove Studio and Lichtblick turn a channel's ``jsonschema`` into datatypes with
``parseJsonSchema`` (``packages/mcap-support/src/parseJsonSchema.ts`` of foxglove/studio and of
lichtblick-suite/lichtblick) and drop the channel if that throws. It accepts only:

- an object (``"type": "object"``) with ``properties``, at the top and for every nested object;
- property types ``boolean``, ``string`` (plain, or ``contentEncoding: base64`` for bytes),
  ``number``, ``integer``, ``object`` and ``array`` whose ``items`` is one of boolean, plain
  string, number, integer or object;
- ``oneOf`` only as an enum: every alternative a number ``const`` (Foxglove's own JSON schemas
  write enums so; we write them as ``integer``);
- no type lists (``["number", "null"]``), no ``null``, nothing else (``anyOf`` alone has no
  ``type``). It reads no ``required``, ``minimum`` or ``minItems``: those are for validators.

So nothing here may be null. JSON has no NaN or inf either: a field whose value is NaN, inf or
None is left out of the message (``without_nulls``), and readers take a property of the schema
that a message lacks for None (``flightlog.read_flight`` does).

Foxglove's message schemas (``RAW_IMAGE``, ``COMPRESSED_IMAGE``, ``LOCATION_FIX``,
``POSE_IN_FRAME``) are derived by ``foxglove_schema`` from the protobuf descriptors of
``foxglove_schemas_protobuf``, the definitions Foxglove publishes on PyPI (the only module
importing it); they match Foxglove's published JSON schemas (npm ``@foxglove/schemas``) but for
the descriptions and enums (tests/unit/test_foxglove_schemas.py compares them). Our own message
definitions are tables of ``Field`` (name, kind, description, required): the schema and the
values written come from the same table, so a new field is one line. MAVLink messages get their
properties from the message itself (``mavlink_properties``: pymavlink's field names, C types,
array lengths and units, read by duck typing) or, for a plain dict of fields, from the values
(``infer_properties``).

Pure functions: no I/O, no pymavlink import.
"""

from __future__ import annotations

import copy
import enum
import operator
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.descriptor import FieldDescriptor as _FD

from avdm_uav.jsonsafe import finite_or_none, json_safe

__all__ = [
    "COMPRESSED_IMAGE",
    "LOCATION_FIX",
    "POSE_IN_FRAME",
    "RAW_IMAGE",
    "Field",
    "JsonSchema",
    "Kind",
    "fields_schema",
    "foxglove_schema",
    "infer_properties",
    "json_object",
    "mavlink_properties",
    "object_schema",
    "values_reader",
    "with_properties",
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
    required: bool = False  # every message has it (never None, NaN or infinite)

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
    schema = object_schema(title, description, {f.name: f.property() for f in fields})
    return schema | {"required": [f.name for f in fields if f.required]}


# -- Foxglove's own schemas ---------------------------------------------------------------------
_PROTO_KINDS: tuple[tuple[tuple[int, ...], JsonSchema], ...] = (  # protobuf field types -> Foxglove's JSON for them
    ((_FD.TYPE_DOUBLE, _FD.TYPE_FLOAT), {"type": "number"}),
    (
        (_FD.TYPE_INT32, _FD.TYPE_INT64, _FD.TYPE_SINT32, _FD.TYPE_SINT64, _FD.TYPE_SFIXED32, _FD.TYPE_SFIXED64),
        {"type": "integer"},
    ),
    ((_FD.TYPE_UINT32, _FD.TYPE_UINT64, _FD.TYPE_FIXED32, _FD.TYPE_FIXED64), {"type": "integer", "minimum": 0}),
    ((_FD.TYPE_BOOL,), {"type": "boolean"}),
    ((_FD.TYPE_STRING,), {"type": "string"}),
    ((_FD.TYPE_BYTES,), {"type": "string", "contentEncoding": "base64"}),
)
_PROTO_SCALARS = {t: schema for types, schema in _PROTO_KINDS for t in types}
_NSEC = {"type": "integer", "minimum": 0, "maximum": 999_999_999}
_PROTO_TIMES: dict[str, JsonSchema] = {  # Foxglove's time and duration: {sec, nsec} integers
    "google.protobuf.Timestamp": {"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": _NSEC}},
    "google.protobuf.Duration": {"type": "object", "title": "duration", "properties": {"sec": {"type": "integer"}, "nsec": _NSEC}},
}  # fmt: skip


def foxglove_schema(message: Any, optional: Collection[str] = (), lengths: Mapping[str, int] | None = None) -> JsonSchema:
    """The JSON schema of one of Foxglove's messages, derived from its protobuf descriptor
    (``message``: a class of ``foxglove_schemas_protobuf``, Foxglove's own definitions, or its
    ``DESCRIPTOR``) the way Foxglove's published JSON schemas are written: the fields in
    declaration order, each scalar its JSON type (unsigned integers with ``minimum`` 0), bytes a
    base64 ``string``, a Timestamp (Duration) Foxglove's ``time`` (``duration``) object of
    ``sec`` and ``nsec`` integers, other messages nested objects titled with their full name,
    repeated fields arrays; every field ``required`` but the proto3 ``optional`` ones.

    Two things the descriptor cannot say are arguments: ``optional``, top-level fields the
    published schema leaves out of ``required`` although protobuf cannot mark them (repeated
    fields such as ``LocationFix.metadata``), and ``lengths``, arrays of a fixed length
    (``minItems`` = ``maxItems``). One difference is on purpose: an enum is an ``integer``
    within its values' range, its names in the description, where Foxglove's JSON writes a
    ``oneOf`` of constants. Descriptions are not in the descriptors and are left out."""
    descriptor = getattr(message, "DESCRIPTOR", message)
    lengths = dict(lengths or {})
    unknown = (set(optional) | set(lengths)) - set(descriptor.fields_by_name)
    if unknown:
        raise ValueError(f"{descriptor.full_name} has no field {', '.join(sorted(unknown))}")
    properties: dict[str, JsonSchema] = {}
    for f in descriptor.fields:
        if f.message_type is not None:
            time = _PROTO_TIMES.get(f.message_type.full_name)
            item = copy.deepcopy(time) if time is not None else foxglove_schema(f.message_type)
        elif f.enum_type is not None:
            values = sorted((v.number, v.name) for v in f.enum_type.values)
            names = ", ".join(f"{n} {name}" for n, name in values)
            item = {"type": "integer", "minimum": values[0][0], "maximum": values[-1][0],
                    "description": f"{f.enum_type.full_name}: {names}"}  # fmt: skip
        else:
            item = dict(_PROTO_SCALARS[f.type])
        if f.is_repeated:
            item = {"type": "array", "items": item}
            if f.name in lengths:
                item |= {"minItems": lengths[f.name], "maxItems": lengths[f.name]}
        properties[f.name] = item
    required = [f.name for f in descriptor.fields if f.containing_oneof is None and f.name not in optional]
    return {"title": descriptor.full_name, "type": "object", "properties": properties, "required": required}


def with_properties(schema: JsonSchema, extra: Mapping[str, JsonSchema], description: str | None = None) -> JsonSchema:
    """``schema`` with more (optional) properties after its own."""
    out = {**schema, "properties": {**schema["properties"], **extra}}
    return out if description is None else {**out, "description": description}


RAW_IMAGE = foxglove_schema(RawImage)  # what /camera/image follows (plus its own seq and t_s)
COMPRESSED_IMAGE = foxglove_schema(CompressedImage)  # for compressed frames (not written yet)
LOCATION_FIX = foxglove_schema(LocationFix, optional=("metadata",), lengths={"position_covariance": 9})
POSE_IN_FRAME = foxglove_schema(PoseInFrame)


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
