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

import math
import typing
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Discriminator, Field, model_validator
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


def model_tag(default: str, key: str = "model") -> Discriminator:
    """Discriminator of a union of tables tagged by their ``key`` entry; a table without it is the
    ``default`` variant (use with ``Annotated[A, Tag("a")] | Annotated[B, Tag("b")]``)."""

    def tag(v):
        return v.get(key, default) if isinstance(v, dict) else getattr(v, key, None)

    tag.key = key  # read back by the error messages of the scenario files
    return Discriminator(tag)


def _radians(v):
    if isinstance(v, bool):
        return v  # left for the type check to reject
    if isinstance(v, int | float):
        return math.radians(v)
    if isinstance(v, list | tuple) and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
        return [math.radians(x) for x in v]
    return v  # a wrong type: the field's own check names it


class Config(BaseModel):
    """Base of every settings object: frozen, no unknown keys, strict finite numbers, ``_deg`` keys."""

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
