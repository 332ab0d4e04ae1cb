"""Typed Arrow tables from the writer's input: strict column checks, then Parquet in and out.

pyarrow alone would accept '1' for an int64 column or 1 for a bool; the checks here refuse every value
whose kind differs from the schema's and name the table and column, so that a wrong dtype fails on
write instead of turning up in a trainer.
"""

from __future__ import annotations

import datetime as dt
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from sacrum_data.dataset.schema import FORMAT_VERSION, FieldSpec, TableSpec
from sacrum_data.dataset.schema_files import format_arrow_type
from sacrum_data.errors import DatasetFormatError

PARQUET_COMPRESSION = "zstd"


def is_null(value: Any) -> bool:
    """Whether a Python value stands for a missing one (None, NaN, pd.NA, NaT)."""
    if value is None or value is pd.NA or value is pd.NaT:
        return True
    return isinstance(value, float | np.floating) and math.isnan(value)


def _value_matches(type_: pa.DataType, value: Any) -> bool:
    if isinstance(value, bool | np.bool_):
        return bool(pa.types.is_boolean(type_))
    if pa.types.is_integer(type_):
        return isinstance(value, int | np.integer)
    if pa.types.is_floating(type_):
        return isinstance(value, int | float | np.integer | np.floating)
    if pa.types.is_string(type_):
        return isinstance(value, str)
    if pa.types.is_timestamp(type_):
        return isinstance(value, dt.datetime) and value.tzinfo is not None
    if pa.types.is_list(type_):
        return isinstance(value, list | tuple | np.ndarray) and all(
            not is_null(item) and _value_matches(type_.value_type, item) for item in value
        )
    return False


def value_problem(spec: FieldSpec, value: Any) -> str | None:
    """What is wrong with one value for a column, or None when it fits (nulls only where nullable)."""
    if is_null(value):
        return None if spec.nullable else f"column '{spec.name}' may not be null"
    if _value_matches(spec.type, value):
        return None
    hint = " (give a timezone-aware UTC datetime)" if pa.types.is_timestamp(spec.type) else ""
    return (
        f"column '{spec.name}' must be {format_arrow_type(spec.type)}, "
        f"got {value!r} ({type(value).__name__}){hint}"
    )


def _dtype_matches(type_: pa.DataType, dtype: Any) -> bool | None:
    """Whether a pandas dtype fits an Arrow type; None when only the values can tell (object)."""
    if dtype == np.dtype(object):
        return None
    if pa.types.is_boolean(type_):
        return pd.api.types.is_bool_dtype(dtype)
    if pd.api.types.is_bool_dtype(dtype):
        return False
    if pa.types.is_integer(type_):
        return pd.api.types.is_integer_dtype(dtype)
    if pa.types.is_floating(type_):
        return pd.api.types.is_float_dtype(dtype) or pd.api.types.is_integer_dtype(dtype)
    if pa.types.is_string(type_):
        return True if isinstance(dtype, pd.StringDtype) else None
    if pa.types.is_timestamp(type_):
        return isinstance(dtype, pd.DatetimeTZDtype)
    return False


def column_problem(spec: FieldSpec, series: pd.Series[Any]) -> str | None:
    """What is wrong with a pandas column for a table column, or None when it fits."""
    missing = int(series.isna().sum())
    if missing and not spec.nullable:
        return f"column '{spec.name}' has {missing} missing value(s) and may not be null"
    if missing == len(series):
        return None
    matches = _dtype_matches(spec.type, series.dtype)
    if matches is None:
        for value in series.tolist():
            problem = value_problem(spec, value)
            if problem is not None:
                return problem
        return None
    if matches:
        return None
    hint = " (localize it: .dt.tz_localize('UTC'))" if pa.types.is_timestamp(spec.type) else ""
    return f"column '{spec.name}' has dtype {series.dtype}, expected {format_arrow_type(spec.type)}{hint}"


def convert_column(spec: FieldSpec, values: Any) -> tuple[pa.Array | None, str | None]:
    """Values as an Arrow array of the column's type (no strict kind check), or the problem."""
    try:
        return pa.array(values, type=spec.type, from_pandas=True, safe=True), None
    except (pa.ArrowException, ValueError, TypeError, OverflowError) as exc:
        return None, f"column '{spec.name}' does not convert to {format_arrow_type(spec.type)}: {exc}"


def _raise(context: str, problems: Sequence[str]) -> None:
    if problems:
        raise DatasetFormatError(f"{context}: " + "; ".join(problems) + ".")


def table_from_frame(
    spec: TableSpec,
    frame: pd.DataFrame,
    *,
    context: str,
    fill: Mapping[str, Any] | None = None,
    optional: Sequence[str] = (),
) -> pa.Table:
    """A typed table from a DataFrame, refusing missing, extra and mistyped columns.

    Args:
        spec: the table the rows belong to.
        frame: one column per table column (any order); the index is ignored.
        context: names the input in errors, e.g. "bins table of subject 'S01'".
        fill: columns not in `frame` that take one value in every row (e.g. subject_id); a column
            given both ways must hold that value.
        optional: nullable columns that may be absent (they are then all null).

    Raises:
        DatasetFormatError: every problem found, naming the table and column.
    """
    fill = dict(fill or {})
    problems = [f"unexpected column '{name}'" for name in frame.columns if name not in spec.names]
    arrays: list[pa.Array] = []
    for field in spec.fields:
        array, problem = _column_array(field, frame, fill, optional)
        if problem is not None:
            problems.append(problem)
        elif array is not None:
            arrays.append(array)
    _raise(context, problems)
    return pa.Table.from_arrays(arrays, schema=spec.schema)


def _column_array(
    field: FieldSpec, frame: pd.DataFrame, fill: Mapping[str, Any], optional: Sequence[str]
) -> tuple[pa.Array | None, str | None]:
    n_rows = len(frame)
    if field.name in fill:
        value = fill[field.name]
        if field.name in frame.columns and not (frame[field.name] == value).all():
            return None, f"column '{field.name}' must be {value!r} in every row"
        return convert_column(field, [value] * n_rows)
    if field.name not in frame.columns:
        if field.name in optional and field.nullable:
            return pa.nulls(n_rows, type=field.type), None
        return None, f"missing column '{field.name}' ({format_arrow_type(field.type)})"
    problem = column_problem(field, frame[field.name])
    if problem is not None:
        return None, problem
    return convert_column(field, frame[field.name])


def table_from_rows(
    spec: TableSpec, rows: Sequence[Mapping[str, Any]], *, context: str, optional: Sequence[str] = ()
) -> pa.Table:
    """A typed table from Python rows (dicts), with the same checks as `table_from_frame`."""
    problems: list[str] = []
    for row in rows:
        problems += [f"unexpected column '{key}'" for key in row if key not in spec.names]
        for field in spec.fields:
            if field.name not in row:
                if not (field.name in optional and field.nullable):
                    problems.append(f"missing column '{field.name}' ({format_arrow_type(field.type)})")
                continue
            problem = value_problem(field, row[field.name])
            if problem is not None:
                problems.append(problem)
    _raise(context, problems)
    arrays: list[pa.Array] = []
    for field in spec.fields:
        values = [None if is_null(v := row.get(field.name)) else v for row in rows]
        array, problem = convert_column(field, values)
        _raise(context, [problem] if problem else [])
        arrays.append(array)
    return pa.Table.from_arrays(arrays, schema=spec.schema)


def sort_table(spec: TableSpec, table: pa.Table) -> pa.Table:
    """The rows in key order, as the spec's exact types, so that the same rows always give the same file."""
    return table.cast(spec.schema).sort_by([(name, "ascending") for name in spec.key])


def write_parquet(table: pa.Table, path: Path) -> None:
    """Write a table without pandas metadata and fsync it."""
    pq.write_table(table.replace_schema_metadata(None), path, compression=PARQUET_COMPRESSION)
    with open(path, "rb") as stream:
        os.fsync(stream.fileno())


def schema_problems(expected: pa.Schema, actual: pa.Schema, *, strict: bool = True) -> list[str]:
    """Every difference between a table file's schema and the format's: columns, types, nullability.

    Args:
        expected: the format's schema.
        actual: the file's.
        strict: also compare nullability and column order (validation does; a reader need not, since
            files written by other tools mark every column nullable).
    """
    problems: list[str] = []
    actual_names = list(actual.names)
    for field in expected:
        if field.name not in actual_names:
            problems.append(f"missing column '{field.name}' ({format_arrow_type(field.type)})")
            continue
        found = actual.field(field.name)
        if not found.type.equals(field.type):
            problems.append(
                f"column '{field.name}' is {found.type}, expected {format_arrow_type(field.type)}"
            )
        if strict and found.nullable != field.nullable:
            problems.append(f"column '{field.name}' nullable is {found.nullable}, expected {field.nullable}")
    problems += [f"unexpected column '{name}'" for name in actual_names if name not in expected.names]
    if strict and not problems and actual_names != list(expected.names):
        problems.append(f"columns are in the order {actual_names}, expected {list(expected.names)}")
    return problems


def read_table_file(path: Path) -> pa.Table:
    """A Parquet file as Arrow, fully validated (UTF-8 included), so that a damaged file fails here.

    Raises:
        pyarrow.ArrowException, OSError, ValueError: what pyarrow raises for a damaged file.
    """
    table = pq.read_table(path)
    _ = table.schema.names  # decodes the names: a damaged footer raises UnicodeDecodeError here
    table.validate(full=True)
    return table


def read_parquet(path: Path, spec: TableSpec, *, format_version: int = FORMAT_VERSION) -> pa.Table:
    """Read one table file, refusing one whose columns or types differ from the format's.

    A file of an older `format_version` is checked against the table as of that version and read as the
    current one (`upgrade_table`).

    Raises:
        DatasetFormatError: the file cannot be read, has other columns or types, or holds nulls where
            the format has none (names the file).
    """
    current, spec = spec, spec.as_of(format_version)
    try:
        table = read_table_file(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise DatasetFormatError(
            f"Cannot read '{path}': {exc}. Run: sacrum-data validate {path.parent}"
        ) from exc
    problems = schema_problems(spec.schema, table.schema, strict=False)
    if not problems:
        problems = [
            f"column '{f.name}' holds nulls"
            for f in spec.fields
            if not f.nullable and table.column(f.name).null_count
        ]
    if problems:
        raise DatasetFormatError(
            f"'{path}' does not have the {spec.name} table's schema: {'; '.join(problems)}. "
            f"Run: sacrum-data validate {path.parent}"
        )
    # Parquet names list items 'element', Arrow 'item': cast, so that tables read and built compare equal.
    table = table.select(list(spec.names)).replace_schema_metadata(None).cast(spec.schema)
    return upgrade_table(current, table)


def upgrade_table(spec: TableSpec, table: pa.Table) -> pa.Table:
    """A table of an older format version (`TableSpec.as_of`) with the columns added since, each holding
    the value it stood for in that version (`FieldSpec.before`), in the spec's column order."""
    for index, field in enumerate(spec.fields):
        if field.name not in table.column_names:
            values = pa.array([field.before] * len(table), type=field.type)
            table = table.add_column(index, field.to_arrow(), values)
    return table


def _edit_positions(
    spec: TableSpec, table: pa.Table, edits: pd.DataFrame
) -> tuple[list[tuple[Any, ...]], list[str]]:
    """The key of every edited row, and the problems with the keys (missing columns, unknown rows)."""
    problems = [f"missing key column '{k}'" for k in spec.key if k not in edits.columns]
    problems += [f"unknown column '{c}'" for c in edits.columns if c not in spec.names]
    if problems:
        return [], problems
    columns = []
    for name in spec.key:
        array, problem = convert_column(spec.field(name), edits[name])
        if array is None:
            return [], [str(problem)]
        columns.append(array.to_pylist())
    keys = list(zip(*columns, strict=True))
    stored = set(zip(*(table.column(k).to_pylist() for k in spec.key), strict=True))
    unknown = [key for key in keys if key not in stored]
    if unknown:
        problems.append(f"{len(unknown)} row(s) are not in the dataset, e.g. {unknown[0]}")
    if len(set(keys)) != len(keys):
        problems.append("some rows are given more than once")
    return keys, problems


def apply_edits(
    spec: TableSpec, table: pa.Table, edits: pd.DataFrame, *, context: str
) -> tuple[pa.Table, set[str]]:
    """The table with the editable columns of the given rows replaced, and the subjects that changed.

    Args:
        spec: the table's spec (its key and editable columns).
        table: the stored table.
        edits: rows by key; editable columns are set, other columns must hold the stored values.
        context: names the edit in errors.

    Raises:
        DatasetFormatError: every problem: unknown rows or columns, wrong dtypes, changed fixed columns.
    """
    keys, problems = _edit_positions(spec, table, edits)
    _raise(context, problems)
    stored_keys = zip(*(table.column(k).to_pylist() for k in spec.key), strict=True)
    index = {key: i for i, key in enumerate(stored_keys)}
    positions = [index[key] for key in keys]
    changed: set[str] = set()
    for column in (c for c in edits.columns if c not in spec.key):
        field_spec = spec.field(column)
        editable = column in spec.editable
        problem = column_problem(field_spec, edits[column]) if editable else None
        given, conversion_problem = convert_column(field_spec, edits[column])
        if problem or given is None:
            problems.append(problem or str(conversion_problem))
        elif not editable:
            if not given.equals(table.column(column).take(positions).combine_chunks()):
                problems.append(f"column '{column}' cannot be changed here (editable: {list(spec.editable)})")
        else:
            values = table.column(column).to_pylist()
            for key, position, value in zip(keys, positions, given.to_pylist(), strict=True):
                if values[position] != value:
                    changed.add(str(key[0]))
                    values[position] = value
            where = table.schema.get_field_index(column)
            table = table.set_column(where, field_spec.to_arrow(), pa.array(values, field_spec.type))
    _raise(context, problems)
    return table, changed
