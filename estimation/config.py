"""The typed configuration base shared by every settings object of the toolkit (pydantic v2).

A settings object (``UavConfig``, ``PlannerConfig``, ``CorrectionConfig``, the sensor errors, the
filter settings, a scenario's tables) is a frozen :class:`Config`: unknown keys, wrong types and
values outside their range are validation errors, and a scenario file's table *is* such an object,
so every rule is written once. Conventions:

* SI units inside (m, s, rad). A field marked :data:`ANGLE` may also be given in degrees under the
  key ``NAME_deg`` (a scenario file's convention; converted on validation, stored in radians).
* Strict types: no string-to-number coercion; an integer is accepted where a float is expected,
  and a list where a fixed-length vector (a tuple) is expected. Floats must be finite.
* Field documentation is the attribute docstring under each field; the scenario-file reference
  (docs/scenarios.md) is generated from it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Discriminator, Field, Tag, model_validator
from pydantic_core import to_jsonable_python


class _AngleMark:
    """Metadata marking a field (rad or rad/s) that a file may give in degrees as ``NAME_deg``."""

    def __repr__(self):
        return "ANGLE"


ANGLE = _AngleMark()


def as_tuple(v):
    """A list (a TOML array) or a numpy array given for a fixed-length vector becomes a tuple."""
    if isinstance(v, np.ndarray):
        return tuple(v.tolist())
    return tuple(v) if isinstance(v, list) else v


PositiveFloat = Annotated[float, Field(gt=0)]
NonNegativeFloat = Annotated[float, Field(ge=0)]
Vec2 = Annotated[tuple[float, float], BeforeValidator(as_tuple)]
Vec3 = Annotated[tuple[float, float, float], BeforeValidator(as_tuple)]
PositiveVec2 = Annotated[tuple[PositiveFloat, PositiveFloat], BeforeValidator(as_tuple)]
PositiveVec3 = Annotated[tuple[PositiveFloat, PositiveFloat, PositiveFloat], BeforeValidator(as_tuple)]
NonNegativeVec3 = Annotated[
    tuple[NonNegativeFloat, NonNegativeFloat, NonNegativeFloat], BeforeValidator(as_tuple)
]


@dataclasses.dataclass(frozen=True, slots=True)
class TagDiscriminator(Discriminator):
    """A pydantic ``Discriminator`` that also names the ``key`` selecting the variant and its
    ``default`` (read by the error messages and the reference docs; :func:`model_tag`)."""

    key: str = "model"
    default: str = ""


def model_tag(default: str, key: str = "model") -> Discriminator:
    """Discriminator of a union of tables tagged by their ``key`` entry; a table without it is the
    ``default`` variant (use with ``Annotated[A, Tag("a")] | Annotated[B, Tag("b")]``)."""

    def tag(v):
        return v.get(key, default) if isinstance(v, dict) else getattr(v, key, None)

    return TagDiscriminator(tag, key=key, default=default)


# ---- the model walker: the settings' type trees, for the error messages and the reference ---------
def unwrap(tp):
    """``(type, metadata)`` with the ``Annotated`` layers removed."""
    meta = []
    while typing.get_origin(tp) is Annotated:
        tp, *m = typing.get_args(tp)
        meta = m + meta
    return tp, meta


def field_type(field):
    """A model field's type with its metadata (constraints, a discriminator) as ``Annotated``."""
    meta = [
        *field.metadata,
        *([field.discriminator] if isinstance(field.discriminator, Discriminator) else []),
    ]
    return Annotated[(field.annotation, *meta)] if meta else field.annotation


def is_union(tp) -> bool:
    return typing.get_origin(tp) in (typing.Union, types.UnionType)


def tables_of(tp) -> dict:
    """The models (tables) a field of type ``tp`` holds, by variant tag (``None`` when untagged)."""
    tp, _ = unwrap(tp)
    if is_union(tp):
        out = {}
        for arg in typing.get_args(tp):
            tag = next((m.tag for m in unwrap(arg)[1] if isinstance(m, Tag)), None)
            for t, m in tables_of(arg).items():
                out[tag if tag is not None else t] = m
        return out
    if typing.get_origin(tp) in (list, tuple):
        args = typing.get_args(tp)
        return tables_of(args[0]) if args else {}
    return {None: tp} if isinstance(tp, type) and issubclass(tp, BaseModel) else {}


def discriminator_key(tp) -> str:
    """The key that selects a union's variant (``model_tag``'s :class:`TagDiscriminator`), else ``model``."""
    tp, meta = unwrap(tp)
    for m in meta:
        if isinstance(m, TagDiscriminator):
            return m.key
    if is_union(tp):  # e.g. an optional tagged union
        for arg in typing.get_args(tp):
            if arg is not type(None):
                return discriminator_key(arg)
    return "model"


def _radians(v):
    if isinstance(v, bool):
        return v  # left for the type check to reject
    if isinstance(v, int | float):
        return math.radians(v)
    if isinstance(v, list | tuple) and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
        return [math.radians(x) for x in v]
    return v  # a wrong type: the field's own check names it


#: Largest magnitude a real-valued setting may have: larger is nothing physical in this toolkit
#: (10^6 km, 10^9 m/s, a std of 10^9) and its squares and products overflow or swamp the others.
MAX_MAGNITUDE = 1e9
#: Smallest magnitude a non-zero real-valued setting may have: its inverse square still fits a double.
MIN_MAGNITUDE = 1e-15


def _magnitude_problem(v) -> str:
    """Why a float (or each float of a tuple) is out of :data:`MAX_MAGNITUDE`/:data:`MIN_MAGNITUDE`."""
    for x in v if isinstance(v, tuple) else (v,):
        if isinstance(x, float) and (abs(x) > MAX_MAGNITUDE or 0 < abs(x) < MIN_MAGNITUDE):
            return f"must have a magnitude between {MIN_MAGNITUDE:g} and {MAX_MAGNITUDE:g} (or be 0)"
    return ""


class Config(BaseModel):
    """Base of every settings object: frozen, no unknown keys, strict finite numbers of magnitudes
    from :data:`MIN_MAGNITUDE` to :data:`MAX_MAGNITUDE` (or 0), ``_deg`` keys."""

    model_config = ConfigDict(
        frozen=True, extra="forbid", strict=True, allow_inf_nan=False, use_attribute_docstrings=True
    )

    @classmethod
    def angle_fields(cls) -> frozenset[str]:
        """Names of the fields that may be given in degrees as ``NAME_deg``."""
        return frozenset(n for n, f in cls.model_fields.items() if any(m is ANGLE for m in f.metadata))

    @model_validator(mode="before")
    @classmethod
    def _degrees_to_radians(cls, data: Any):
        if not isinstance(data, dict):
            return data
        angles = cls.angle_fields()
        out = None
        for key in data:
            name = key[:-4] if key.endswith("_deg") else None
            if name in angles:
                if name in data:
                    raise ValueError(f"{name} and {key} both given: give one (rad, or deg as {key})")
                out = dict(data) if out is None else out
                out[name] = _radians(out.pop(key))
        return data if out is None else out

    @model_validator(mode="after")
    def _magnitudes(self):
        for name in type(self).model_fields:
            v = getattr(self, name)
            why = _magnitude_problem(v)
            if why:
                shown = f"[{', '.join(f'{x:g}' for x in v)}]" if isinstance(v, tuple) else f"{v:g}"
                raise ValueError(f"{name} = {shown}: {why}")
        return self

    def replace(self, **changes):
        """A validated copy with some fields changed (like ``dataclasses.replace``)."""
        return type(self)(**{**dict(self), **changes})


def non_default(model: BaseModel) -> dict:
    """The JSON-ready values of a settings object that differ from their defaults, recursively
    (nested tables and lists of tables are compared field by field). A field without a default and
    the tag of a tagged table (a field whose type is a ``Literal`` of one value) are always kept, so
    that two different settings never read the same."""
    out = {}
    for name, field in type(model).model_fields.items():
        value = getattr(model, name)
        tag = typing.get_origin(field.annotation) is Literal and len(typing.get_args(field.annotation)) == 1
        if not (field.is_required() or tag):
            default = field.get_default(call_default_factory=True)
            if to_jsonable_python(value) == to_jsonable_python(default):
                continue
        out[name] = _non_default_value(value)
    return out


def _non_default_value(value):
    if isinstance(value, BaseModel):
        return non_default(value)
    if isinstance(value, list | tuple) and any(isinstance(v, BaseModel) for v in value):
        return [_non_default_value(v) for v in value]
    return to_jsonable_python(value)


# ---- settings as TOML (the one writer: scenario files, `cooptrack config`, the generated C's README) --
def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} as a TOML value")


def _degrees_comment(v) -> str:
    if isinstance(v, list):
        return "  # = [" + ", ".join(f"{math.degrees(x):.6g}" for x in v) + "] in degrees"
    return f"  # = {math.degrees(v):.6g} in degrees"


def _is_table_array(v) -> bool:
    return isinstance(v, list | tuple) and bool(v) and all(isinstance(x, BaseModel) for x in v)


def _write(lines: list[str], obj: BaseModel, prefix: str) -> None:
    data = obj.model_dump(mode="json")
    angles = obj.angle_fields() if isinstance(obj, Config) else frozenset()
    keys = sorted(type(obj).model_fields, key=lambda k: k not in ("model", "solver"))  # the variant tag first
    tables = [k for k in keys if isinstance(getattr(obj, k), BaseModel) or _is_table_array(getattr(obj, k))]
    for k in keys:
        if k not in tables and data[k] is not None:
            lines.append(f"{k} = {toml_value(data[k])}" + (_degrees_comment(data[k]) if k in angles else ""))
    for k in tables:
        v = getattr(obj, k)
        for item, brackets in [(v, "[{}]")] if isinstance(v, BaseModel) else [(x, "[[{}]]") for x in v]:
            lines += ["", brackets.format(f"{prefix}{k}")]
            _write(lines, item, f"{prefix}{k}.")


def to_toml(config: BaseModel, header: str = "", table: str = "") -> str:
    """``config`` with every default, as TOML text that validates back to an equal object (unset
    optional values left out); with ``table`` (e.g. ``"planner"``) as that table of a larger file."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    if table:
        lines.append(f"[{table}]")
    _write(lines, config, f"{table}." if table else "")
    return "\n".join(lines).lstrip("\n") + "\n"
