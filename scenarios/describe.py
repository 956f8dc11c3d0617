"""The configuration models written out: a resolved config as TOML, and the file-format reference.

:func:`to_toml` prints a validated configuration with every default filled in (SI units, angles in
radians with their degrees in a comment); loading that text again gives the same scenario, the same
fingerprint. :func:`reference` renders every table and key of every experiment as Markdown, straight
from the models, for docs/scenarios.md (``make docs``; a test keeps the file equal to it).
"""

from __future__ import annotations

import json
import math
import re
import types
import typing
from typing import Annotated, Literal, get_args, get_origin

from pydantic import BaseModel

from estimation.config import Config, discriminator_key, field_type, tables_of, toml_value, unwrap
from scenarios.tables import markdown_table

# ---- TOML ----------------------------------------------------------------------------------------


# ---- the file-format reference -------------------------------------------------------------------


_BOUNDS = (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))  # annotated-types' Gt, Ge, Lt, Le


def _constraints(meta, angle=False) -> str:
    """``"> 0 and <= 90"`` from annotated-types bounds (in degrees for an angle)."""
    out = []
    for m in meta:
        for attr, op in _BOUNDS:
            if type(m).__name__ == attr.capitalize():
                v = getattr(m, attr)
                out.append(f"{op} {math.degrees(v) if angle else v:.6g}")
    return " and ".join(out)


def _type_text(tp, angle=False) -> str:
    """What a key accepts, in words."""
    meta = []
    while get_origin(tp) is Annotated:
        tp, *m = get_args(tp)
        meta += m
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(f"`{json.dumps(a)}`" for a in get_args(tp))
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        text = " or ".join(_type_text(a, angle) for a in args)
        return text + (" (may be left out)" if len(args) < len(get_args(tp)) else "")
    if origin is tuple:
        items = get_args(tp)
        item_meta = [m for x in getattr(items[0], "__metadata__", ()) for m in getattr(x, "metadata", [x])]
        each = _constraints(item_meta, angle)
        count = "" if Ellipsis in items else f"{len(items)} "  # tuple[X, ...]: any length
        return f"list of {count}numbers" + (f", each {each}" if each else "")
    if any(getattr(getattr(m, "func", None), "__name__", "") == "_check_name" for m in meta):
        return "name (letters, digits, `.`, `_`, `-`)"
    names = {float: "number", int: "integer", str: "string", bool: "true or false"}
    limits = _constraints(meta, angle)
    return names.get(tp, getattr(tp, "__name__", str(tp))) + (f" {limits}" if limits else "")


def _float_text(x) -> str:
    return f"{x:.6g}" if isinstance(x, float) else toml_value(x)


def _default_text(field, angle: bool) -> str:
    if field.is_required():
        return "required"
    d = field.get_default(call_default_factory=True)
    if isinstance(d, BaseModel):
        return "its table's"
    if d is None:
        return "unset"
    if isinstance(d, list) and not d:
        return "none"
    d = list(d) if isinstance(d, tuple) else d
    if angle and not isinstance(d, bool):
        d = [math.degrees(x) for x in d] if isinstance(d, list) else math.degrees(d)
    text = "[" + ", ".join(_float_text(x) for x in d) + "]" if isinstance(d, list) else _float_text(d)
    return f"`{text}`"


def _text(doc: str | None) -> str:
    """A docstring as one Markdown line: first paragraph, reST roles and double backticks simplified."""
    first = (doc or "").strip().split("\n\n")[0]
    first = re.sub(r":\w+:`~?([^`]+)`", r"`\1`", first).replace("``", "`").replace("|", "\\|")
    return " ".join(first.split())


def _tables(f):
    """``(brackets, {tag: model})`` when field ``f`` holds tables, else ``None``."""
    models = tables_of(f.annotation)
    if not models:
        return None
    inner, _ = unwrap(f.annotation)
    return ("[[{}]]" if get_origin(inner) is list else "[{}]"), models


def _rows(model, names) -> list[tuple[str, str, str, str]]:
    angles = model.angle_fields() if issubclass(model, Config) else frozenset()
    rows = []
    for name in names:
        f = model.model_fields[name]
        desc = _text(f.description)
        tables = _tables(f)
        if tables:
            kind = "tables" if tables[0] == "[[{}]]" else "table"
            if len(tables[1]) > 1:
                key = discriminator_key(field_type(f))
                desc += f" Variants by `{key}`: " + ", ".join(f"`{json.dumps(t)}`" for t in tables[1]) + "."
            rows.append((f"`{name}`", kind, _default_text(f, False), desc))
            continue
        angle = name in angles
        key = f"`{name}_deg` or `{name}`" if angle else f"`{name}`"
        rows.append((key, _type_text(field_type(f), angle), _default_text(f, angle), desc))
    return rows


def _section(out: list[str], label: str, models: dict, path: str, seen: dict, tag_key: str = "") -> None:
    """Document the table ``label``: one model, or the variants of a union tagged by ``tag_key``."""
    variants = list(models.items())
    first = variants[0][1]
    if tuple(models.values()) in seen:
        out += [f"#### `{label}`", "", f"As `{seen[tuple(models.values())]}` above.", ""]
        return
    seen[tuple(models.values())] = label
    common = [
        n
        for n in first.model_fields
        if all(
            n in m.model_fields and field_type(m.model_fields[n]) == field_type(first.model_fields[n])
            for _, m in variants
        )
    ]

    def table(model, names):
        return [markdown_table(("key", "type", "default", "meaning"), _rows(model, names), align=False), ""]

    doc = _text(first.__doc__) if len(variants) == 1 else "Its keys depend on the variant chosen below."
    out += [f"#### `{label}`", "", doc, ""] + (table(first, common) if common else [])
    nested = [(n, first) for n in common if _tables(first.model_fields[n])]
    for tag, m in variants if len(variants) > 1 else []:
        own = [n for n in m.model_fields if n not in common]
        out += [
            f"##### `{label}` with `{tag_key} = {json.dumps(tag)}`",
            "",
            _text(m.__doc__),
            "",
            *table(m, own),
        ]
        nested += [(n, m) for n in own if _tables(m.model_fields[n])]
    for name, m in nested:
        brackets, sub = _tables(m.model_fields[name])
        sub_label = brackets.format(f"{path}{name}")
        if len(variants) > 1 and name not in common:
            tag = next(t for t, v in variants if v is m)
            sub_label += f" ({tag_key} = {json.dumps(tag)})"
        key = discriminator_key(field_type(m.model_fields[name]))
        _section(out, sub_label, sub, f"{path}{name}.", seen, key)


NOTE = (
    "Keys shown as `X_deg` or `X` are angles or angular rates: give degrees (or degrees per second) "
    "under `X_deg`, radians under `X`; their ranges and defaults are shown in degrees. A table left out "
    "takes its defaults; a key a table does not have is an error."
)


def reference(experiments: dict) -> str:
    """Markdown: every experiment's tables and keys with their type, default and meaning."""
    out, seen = [NOTE, ""], {}
    for name, module in experiments.items():
        model = module.Config
        out += [f'### `experiment = "{name}"`', "", _text(model.__doc__), ""]
        _section(out, f"{name}: top level", {None: model}, "", seen)
    return "\n".join(out).rstrip() + "\n"


START = "<!-- reference: generated by `make docs` -->\n"
END = "<!-- end of the generated reference -->"


def update(path) -> bool:
    """Rewrite the generated reference between the markers of the Markdown file ``path``; True if changed."""
    from pathlib import Path

    from scenarios.experiments import EXPERIMENTS

    path = Path(path)
    text = path.read_text()
    if START not in text or END not in text:
        raise SystemExit(f"{path}: the markers {START.strip()!r} and {END!r} are missing")
    head, rest = text.split(START, 1)
    new = head + START + reference(EXPERIMENTS) + END + rest.split(END, 1)[1]
    if new != text:
        path.write_text(new)
    return new != text


if __name__ == "__main__":
    import sys

    for p in sys.argv[1:]:
        print(f"{p}: {'updated' if update(p) else 'up to date'}")
