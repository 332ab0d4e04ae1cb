"""The published schema files of the grid dataset format (`schemas/`): their Arrow type strings, the
content code describes for them, and reading them back (what `validate` checks a dataset against)."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import pyarrow as pa

from sacrum_data.dataset.schema import FORMAT_VERSION, SCHEMA_DIR_ENV, FieldSpec, TableName, TableSpec
from sacrum_data.errors import SacrumDataError

# --- Arrow type strings, as the schema files spell them -------------------------------------------

_SIMPLE_TYPES: dict[str, pa.DataType] = {
    "int8": pa.int8(),
    "int16": pa.int16(),
    "int32": pa.int32(),
    "int64": pa.int64(),
    "float32": pa.float32(),
    "float64": pa.float64(),
    "bool": pa.bool_(),
    "string": pa.string(),
}
_TIMESTAMP_RE = re.compile(r"timestamp\[(s|ms|us|ns)(?:, *([A-Za-z_/+-]+))?\]")


def format_arrow_type(type_: pa.DataType) -> str:
    """The schema files' spelling of an Arrow type: 'int16', 'list<string>', 'timestamp[us, UTC]'."""
    for text, simple in _SIMPLE_TYPES.items():
        if type_ == simple:
            return text
    if pa.types.is_list(type_):
        return f"list<{format_arrow_type(type_.value_type)}>"
    if pa.types.is_timestamp(type_):
        return f"timestamp[{type_.unit}, {type_.tz}]" if type_.tz else f"timestamp[{type_.unit}]"
    raise ValueError(f"Arrow type {type_} has no spelling in the schema files")


def parse_arrow_type(text: str) -> pa.DataType:
    """The Arrow type a schema file's type string names (ValueError for one it cannot name)."""
    text = text.strip()
    if text in _SIMPLE_TYPES:
        return _SIMPLE_TYPES[text]
    if text.startswith("list<") and text.endswith(">"):
        return pa.list_(parse_arrow_type(text[5:-1]))
    match = _TIMESTAMP_RE.fullmatch(text)
    if match:
        return pa.timestamp(match.group(1), tz=match.group(2))
    raise ValueError(f"unknown Arrow type string {text!r}")


# --- The schema files -------------------------------------------------------------------------------


def describe_table(spec: TableSpec) -> dict[str, Any]:
    """The content of `schemas/<table>.arrow.json` for a table, as this code defines it."""
    return {
        "table": spec.name.value,
        "format_version": FORMAT_VERSION,
        "file": spec.name.file,
        "description": spec.description,
        "key": list(spec.key),
        "fields": [_describe_field(f) for f in spec.fields],
    }


def _describe_field(spec: FieldSpec) -> dict[str, Any]:
    described = {
        "name": spec.name,
        "type": format_arrow_type(spec.type),
        "nullable": spec.nullable,
        "description": spec.description,
    }
    if spec.added_in > 1:
        described |= {"added_in": spec.added_in, "before": spec.before}
    return described


def find_schema_dir() -> Path:
    """The folder with the schema files: $SACRUM_NAV_SCHEMA_DIR, else the source tree's `schemas/`."""
    override = os.environ.get(SCHEMA_DIR_ENV)
    candidate = Path(override) if override else Path(__file__).resolve().parents[2] / "schemas"
    if not (candidate / "dataset.schema.json").is_file():
        raise SacrumDataError(
            f"The dataset schema files are not in '{candidate}'. Set {SCHEMA_DIR_ENV} to the folder "
            "that holds dataset.schema.json (the 'schemas' folder of the sacrum-nav source)."
        )
    return candidate


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SacrumDataError(f"Cannot read schema file '{path}': {exc}") from exc


def read_manifest_schema(schema_dir: Path | None = None) -> dict[str, Any]:
    """The JSON Schema of dataset.json, from `schemas/dataset.schema.json`."""
    folder = schema_dir if schema_dir is not None else find_schema_dir()
    schema: dict[str, Any] = _read_json(folder / "dataset.schema.json")
    return schema


def read_table_schema_file(
    name: TableName, schema_dir: Path | None = None, format_version: int = FORMAT_VERSION
) -> pa.Schema:
    """The Arrow schema that `schemas/<name>.arrow.json` describes, as of `format_version` (the columns
    it marks `added_in` a later version left out).

    Raises:
        SacrumDataError: the file is missing, is not JSON, or names an unknown type.
    """
    folder = schema_dir if schema_dir is not None else find_schema_dir()
    path = folder / f"{name.value}.arrow.json"
    content = _read_json(path)
    try:
        return pa.schema(
            [
                pa.field(f["name"], parse_arrow_type(f["type"]), nullable=f["nullable"])
                for f in content["fields"]
                if f.get("added_in", 1) <= format_version
            ]
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise SacrumDataError(f"Schema file '{path}' is malformed: {exc!r}") from exc
