"""The schema files under schemas/ and the schemas in code agree, both ways."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pyarrow as pa
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sacrum_data.dataset.schema import (
    FORMAT_VERSION,
    READABLE_FORMAT_VERSIONS,
    TABLES,
    TableName,
    check_format_version,
    tables_changed_since,
)
from sacrum_data.dataset.schema_files import (
    describe_table,
    find_schema_dir,
    format_arrow_type,
    parse_arrow_type,
    read_manifest_schema,
    read_table_schema_file,
)
from sacrum_data.errors import DatasetFormatError

SCHEMA_DIR = Path(__file__).resolve().parents[3] / "schemas"


def test_schema_dir_is_the_source_trees() -> None:
    assert find_schema_dir() == SCHEMA_DIR


@pytest.mark.parametrize("name", list(TableName))
def test_table_schema_file_is_what_the_code_describes(name: TableName) -> None:
    on_disk = json.loads((SCHEMA_DIR / f"{name.value}.arrow.json").read_text())
    assert on_disk == describe_table(TABLES[name])


@pytest.mark.parametrize("name", list(TableName))
def test_table_schema_file_parses_to_the_code_schema(name: TableName) -> None:
    from_file = read_table_schema_file(name)
    in_code = TABLES[name].schema
    assert from_file.names == in_code.names
    for field in in_code:
        assert from_file.field(field.name).type.equals(field.type), field.name
        assert from_file.field(field.name).nullable == field.nullable, field.name
    assert from_file.equals(in_code)


@pytest.mark.parametrize("name", list(TableName))
def test_table_schema_files_declare_the_format_version(name: TableName) -> None:
    on_disk = json.loads((SCHEMA_DIR / f"{name.value}.arrow.json").read_text())
    assert on_disk["format_version"] == FORMAT_VERSION
    assert set(on_disk["key"]) <= {f["name"] for f in on_disk["fields"]}


def test_manifest_schema_is_valid_json_schema_2020_12() -> None:
    schema = read_manifest_schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["properties"]["format_version"]["enum"] == list(READABLE_FORMAT_VERSIONS)
    assert READABLE_FORMAT_VERSIONS[-1] == FORMAT_VERSION


def test_label_columns_are_nullable_and_editable() -> None:
    bins = TABLES[TableName.BINS]
    assert all(bins.field(name).nullable for name in bins.editable)
    assert TABLES[TableName.SUBJECTS].editable == ("split",)


_SCALARS = st.sampled_from(
    [pa.int8(), pa.int16(), pa.int32(), pa.int64(), pa.float32(), pa.float64(), pa.bool_(), pa.string()]
)
_TYPES = st.recursive(
    _SCALARS | st.sampled_from([pa.timestamp("us", tz="UTC"), pa.timestamp("ns")]),
    lambda inner: inner.map(pa.list_),
    max_leaves=3,
)


@given(_TYPES)
def test_type_strings_round_trip(type_: pa.DataType) -> None:
    assert parse_arrow_type(format_arrow_type(type_)).equals(type_)


def test_type_strings_read_as_documented() -> None:
    assert format_arrow_type(pa.list_(pa.string())) == "list<string>"
    assert format_arrow_type(pa.timestamp("us", tz="UTC")) == "timestamp[us, UTC]"
    with pytest.raises(ValueError, match="unknown Arrow type"):
        parse_arrow_type("decimal(3, 1)")


def test_newer_format_version_says_upgrade(tmp_path: Path) -> None:
    with pytest.raises(
        DatasetFormatError, match=r"format version 3.*reads versions 1 to 2.*Upgrade sacrum-nav"
    ):
        check_format_version(tmp_path / "dataset.json", {"format": "sacrum-nav-grid", "format_version": 3})


@pytest.mark.parametrize("version", [1, 2])
def test_format_versions_1_and_2_are_read(tmp_path: Path, version: int) -> None:
    check_format_version(tmp_path / "dataset.json", {"format": "sacrum-nav-grid", "format_version": version})


def test_version_1_bins_lack_the_columns_of_borrowed_frames() -> None:
    bins = TABLES[TableName.BINS]
    added = [f.name for f in bins.fields if f not in bins.as_of(1).fields]
    assert added == ["frames_outside", "outside_mm"]
    assert [bins.field(name).before for name in added] == [0, 0.0]
    assert tables_changed_since(1) == (TableName.BINS,)
    assert tables_changed_since(FORMAT_VERSION) == ()
    assert read_table_schema_file(TableName.BINS, format_version=1).equals(bins.as_of(1).schema)
    assert read_table_schema_file(TableName.SUBJECTS, format_version=1).equals(
        TABLES[TableName.SUBJECTS].schema
    )


def test_older_format_version_prints_the_migrate_command(tmp_path: Path) -> None:
    with pytest.raises(DatasetFormatError, match=f"sacrum-data migrate {tmp_path}"):
        check_format_version(tmp_path / "dataset.json", {"format": "sacrum-nav-grid", "format_version": 0})


def test_other_format_is_refused(tmp_path: Path) -> None:
    with pytest.raises(DatasetFormatError, match="not a sacrum-nav grid dataset"):
        check_format_version(tmp_path / "dataset.json", {"format": "lerobot", "format_version": 1})
