"""The config reference, generated from the schema so that it cannot drift from the code.

:func:`config_reference` walks :class:`~edrm.config.Scenario`'s pydantic models (the tagged unions of
``[path]``, ``[load]`` and ``[controller.gains]``, the ``[controllers.NAME]`` sections and the tables
``[nominal.factors]`` and ``[uncertainty.parameters.NAME]`` included) and lists every key the schema
accepts. The type, the default and the allowed values come from the fields themselves (annotation,
default, constraints); the unit, a note on the allowed values and the meaning come from the metadata
each field carries in ``edrm.config._schema`` (:func:`edrm.config._schema.key_doc`). A field without
that metadata is an error here, so a new key cannot be added without its documentation.
"""

from __future__ import annotations

import dataclasses
import re
import types
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import annotated_types
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from edrm.config._schema import Scenario

#: The name standing for a table's own keys in a dotted key, e.g. ``nominal.factors.NAME``.
TABLE_KEY = "NAME"


@dataclasses.dataclass(frozen=True)
class KeyDoc:
    """One key of a scenario file, as the config reference lists it.

    Attributes
    ----------
    key : str
        The dotted key, e.g. ``"motors.R"`` or ``"uncertainty.parameters.NAME.spread"``.
    section : str
        The TOML table it is written in, e.g. ``"[motors]"``; ``""`` for a top-level key.
    type : str
        What the value is, e.g. ``"float or list of float"``.
    default : str
        The default, as TOML text, ``"required"`` where the key must be given, or ``"not set"``.
    unit : str
        The SI unit, or ``"–"`` for a dimensionless value or a name.
    allowed : str
        The allowed values: the schema's constraints, then the field's own note.
    meaning : str
        What the key does.
    """

    key: str
    section: str
    type: str
    default: str
    unit: str
    allowed: str
    meaning: str


def config_reference() -> list[KeyDoc]:
    """Every key :class:`~edrm.config.Scenario` accepts, in the schema's order.

    Returns
    -------
    list of KeyDoc
        One entry per key; a key of a tagged section names the tag it belongs to in ``allowed``.

    Raises
    ------
    TypeError
        If a field of the schema carries no documentation metadata (unit, note, meaning).
    """
    rows: list[KeyDoc] = []
    _walk(Scenario, (), rows, condition="")
    return rows


def config_reference_markdown() -> str:
    """The config reference as Markdown: one table per TOML section, generated from :func:`config_reference`.

    Returns
    -------
    str
        Markdown text, a ``###`` heading per section followed by its table of keys.
    """
    sections: dict[str, list[KeyDoc]] = {}
    for row in config_reference():
        sections.setdefault(row.section, []).append(row)
    lines: list[str] = []
    for section, rows in sections.items():
        lines += ["", f"### {section or 'top level'}", ""]
        lines += ["| key | type | default | unit | allowed | meaning |", "|---|---|---|---|---|---|"]
        for row in rows:
            cells = [f"`{row.key}`", row.type, row.default, row.unit, row.allowed, row.meaning]
            lines.append("| " + " | ".join(_cell(cell) for cell in cells) + " |")
    return "\n".join(lines).lstrip("\n") + "\n"


# -- the walk ---------------------------------------------------------------------------------------------------------


def _walk(model: type[BaseModel], prefix: tuple[str, ...], rows: list[KeyDoc], condition: str) -> None:
    for name, field in model.model_fields.items():
        key = field.alias or name
        path = (*prefix, key)
        models = _models_in(field.annotation)
        value_type = _table_value_type(field.annotation)
        if len(models) > 1:  # a tagged union: the tag's row, then every variant's keys under its tag value
            tag = field.discriminator
            if not isinstance(tag, str):
                raise TypeError(f"{'.'.join(path)}: a union of sections needs a discriminator")
            tag_values = [_literal_values(variant.model_fields[tag].annotation)[0] for variant in models]
            default = getattr(field.get_default(call_default_factory=True), tag)
            tag_field = models[0].model_fields[tag]
            rows.append(_row((*path, tag), tag_field, _toml(default), _literal_type(tag_values), condition))
            for variant, tag_value in zip(models, tag_values, strict=True):
                variant_condition = f"{tag} = {_toml(tag_value)}"
                _walk_variant(variant, path, rows, tag, variant_condition)
        elif len(models) == 1:
            _walk(models[0], path, rows, condition)
        elif value_type is not None and _models_in(value_type):
            _walk(_models_in(value_type)[0], (*path, TABLE_KEY), rows, condition)
        elif value_type is not None:
            table_default = field.get_default(call_default_factory=True)
            rows.append(_row((*path, TABLE_KEY), field, _table_default(table_default), value_type, condition))
        else:
            rows.append(_row(path, field, _field_default(field), field.annotation, condition))


def _walk_variant(
    variant: type[BaseModel], path: tuple[str, ...], rows: list[KeyDoc], tag: str, condition: str
) -> None:
    for name, field in variant.model_fields.items():
        if name == tag:
            continue
        value_type = _table_value_type(field.annotation)
        if _models_in(field.annotation) or (value_type is not None and _models_in(value_type)):
            raise TypeError(f"{'.'.join((*path, name))}: nested sections inside a tagged section are not documented")
        if value_type is not None:  # a table of plain values, e.g. arm.locked.NAME
            table_default = field.get_default(call_default_factory=True)
            rows.append(
                _row(
                    (*path, field.alias or name, TABLE_KEY), field, _table_default(table_default), value_type, condition
                )
            )
            continue
        rows.append(_row((*path, field.alias or name), field, _field_default(field), field.annotation, condition))


def _row(path: tuple[str, ...], field: FieldInfo, default: str, annotation: Any, condition: str) -> KeyDoc:
    key = ".".join(path)
    extra = field.json_schema_extra
    if not isinstance(extra, dict) or "unit" not in extra or not field.description:
        raise TypeError(f"config key {key!r} has no documentation: give it key_doc(unit, note, meaning) in _schema.py")
    allowed = [part for part in (condition and f"with {condition}", _allowed(annotation, field), extra["note"]) if part]
    section = "[" + ".".join(path[:-1]) + "]" if len(path) > 1 else ""
    return KeyDoc(
        key=key,
        section=section,
        type=_type_text(annotation),
        default=default,
        unit=str(extra["unit"]) or "–",
        allowed="; ".join(str(part) for part in allowed) or "any",
        meaning=field.description,
    )


# -- types, constraints, defaults -------------------------------------------------------------------------------------


def _strip(annotation: Any) -> tuple[Any, list[Any]]:
    """The annotation without ``Annotated``, and the metadata that wrapped it."""
    metadata: list[Any] = []
    while get_origin(annotation) is Annotated:
        annotation, *more = get_args(annotation)
        for item in more:
            metadata += item.metadata if isinstance(item, FieldInfo) else [item]
    return annotation, metadata


def _union_members(annotation: Any) -> list[Any]:
    """The members of a union (each still with its own ``Annotated`` metadata), or ``[annotation]``."""
    inner, _ = _strip(annotation)
    if get_origin(inner) in (Union, types.UnionType):
        return [member for arg in get_args(inner) for member in _union_members(arg)]
    return [annotation]


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    members = [_strip(member)[0] for member in _union_members(annotation)]
    return [m for m in members if isinstance(m, type) and issubclass(m, BaseModel)]


def _table_value_type(annotation: Any) -> Any:
    annotation, _ = _strip(annotation)
    if get_origin(annotation) is dict:
        return get_args(annotation)[1]
    return None


def _literal_values(annotation: Any) -> list[Any]:
    annotation, _ = _strip(annotation)
    return list(get_args(annotation)) if get_origin(annotation) is Literal else []


def _literal_type(values: list[Any]) -> Any:
    return Literal[tuple(values)]


def _type_text(annotation: Any) -> str:
    members = _union_members(annotation)
    texts = [_member_text(member) for member in members if _strip(member)[0] is not type(None)]
    text = " or ".join(dict.fromkeys(texts))
    return text + (", optional" if len(texts) < len(members) else "")


def _member_text(annotation: Any) -> str:
    annotation, _ = _strip(annotation)
    if get_origin(annotation) is Literal:
        return "string" if all(isinstance(value, str) for value in get_args(annotation)) else "literal"
    if get_origin(annotation) is list:
        return "list of " + _type_text(get_args(annotation)[0])
    if get_origin(annotation) is dict or annotation is dict:
        return "table"
    if annotation is Any:
        return "any value"
    names = {float: "float", int: "integer", bool: "boolean", str: "string"}
    if annotation in names:
        return names[annotation]
    raise TypeError(f"no text for the type {annotation!r}")


def _allowed(annotation: Any, field: FieldInfo) -> str:
    """The schema's own constraints on a value, as text: literal values, bounds, list lengths."""
    literals = [value for member in _union_members(annotation) for value in _literal_values(member)]
    if literals:
        return ", ".join(_toml(value) for value in literals)
    parts: list[str] = []
    members = _union_members(annotation)
    for member in members:
        inner, metadata = _strip(member)
        if len(members) == 1:  # pydantic keeps a plain field's constraints on the field, not its annotation
            metadata += field.metadata
        if get_origin(inner) is list:
            item, item_metadata = _strip(get_args(inner)[0])
            if get_origin(item) is list:  # a list of pairs or rows: the inner list's length is what is fixed
                item_metadata = _strip(get_args(item)[0])[1] + item_metadata
            parts += [_length_text(metadata), _bounds_text(item_metadata)]
        else:
            parts.append(_bounds_text(metadata))
    return ", ".join(dict.fromkeys(part for part in parts if part))


def _bounds_text(metadata: list[Any]) -> str:
    symbols = {annotated_types.Gt: ("> ", "gt"), annotated_types.Ge: ("≥ ", "ge")}
    symbols |= {annotated_types.Lt: ("< ", "lt"), annotated_types.Le: ("≤ ", "le")}
    texts = []
    for item in metadata:
        if type(item) in symbols:
            symbol, attribute = symbols[type(item)]
            texts.append(symbol + _toml(getattr(item, attribute)))
    return " and ".join(texts)


def _length_text(metadata: list[Any]) -> str:
    low = next((item.min_length for item in metadata if isinstance(item, annotated_types.MinLen)), None)
    high = next((item.max_length for item in metadata if isinstance(item, annotated_types.MaxLen)), None)
    if low is not None and low == high:
        return f"list of {low}"
    if low is not None:
        return f"list of ≥ {low}"
    return ""


def _field_default(field: FieldInfo) -> str:
    if field.is_required():
        return "required"
    value = field.get_default(call_default_factory=True)
    return "not set" if value is None else _toml(value)


def _table_default(table: dict[str, Any]) -> str:
    """A table's default, e.g. ``m1 = 0.7, m2 = 0.7``; for a table of sections, its names."""
    if not table:
        return "empty"
    if all(isinstance(value, BaseModel) for value in table.values()):
        return ", ".join(table) + " (each with the defaults below)"
    return ", ".join(f"{name} = {_toml(value)}" for name, value in table.items())


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return re.sub(r"e([+-])0*(\d)", r"e\1\2", repr(value))
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(item) for item in value) + "]"
    return str(value)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")
