"""validate_dataset: a flipped byte anywhere, missing or extra files, shapes, tables; all problems at once."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from sacrum_data.dataset import Problem, validate_dataset
from sacrum_data.dataset.hashing import dump_manifest, hash_manifest
from tests.factories import rewrite_manifest, write_tiny

DATA_FILES = [
    "dataset.json",
    "subjects.parquet",
    "bins.parquet",
    "frames.parquet",
    "frames/S01.npz",
    "frames/S02.npz",
]


def _files(problems: list[Problem]) -> set[str]:
    return {p.file for p in problems}


def _flip(path: Path, offset: int, mask: int = 0x01) -> None:
    data = bytearray(path.read_bytes())
    data[offset % len(data)] ^= mask
    path.write_bytes(bytes(data))


def test_a_fresh_dataset_is_valid(tiny: Path) -> None:
    assert validate_dataset(tiny) == []


@pytest.mark.parametrize("relpath", DATA_FILES[1:])
@pytest.mark.parametrize("where", [0.0, 0.5, 0.999])
def test_a_flipped_byte_in_a_data_file_is_reported_with_its_name(
    tiny: Path, relpath: str, where: float
) -> None:
    path = tiny / relpath
    _flip(path, int(where * path.stat().st_size))
    problems = validate_dataset(tiny)
    assert relpath in _files(problems)
    assert any("sha256 differs" in p.message for p in problems if p.file == relpath)


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ('"summary": "ingest: added 2', '"summary": "ingest: added 3'),
        ('"rows": 3', '"rows": 4'),
        ('"format_version": 2', '"format_version": 1'),
        ('"bytes": 1', '"bytes": 2'),
        ("  ", "\t"),
        ('"frames_per_bin": 2', '"frames_per_bin": "2"'),
        ("{", "["),
    ],
)
def test_an_edit_of_dataset_json_is_reported(tiny: Path, old: str, new: str) -> None:
    path = tiny / "dataset.json"
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    problems = validate_dataset(tiny)
    assert "dataset.json" in _files(problems)


def test_a_newer_format_version_says_upgrade(tiny: Path) -> None:
    rewrite_manifest(tiny, lambda m: m.__setitem__("format_version", 3))
    assert [p.message for p in validate_dataset(tiny)] == [
        f"'{tiny / 'dataset.json'}' is format version 3; this sacrum-nav reads versions 1 to 2. "
        "Upgrade sacrum-nav (pip install -U sacrum-nav)."
    ]


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("pristine") / "grids"
    write_tiny(root)
    return root


@settings(max_examples=40, deadline=None)
@given(
    relpath=st.sampled_from(DATA_FILES), position=st.floats(0, 1, exclude_max=True), mask=st.integers(1, 255)
)
def test_any_changed_byte_anywhere_is_reported_with_the_file(
    pristine: Path, relpath: str, position: float, mask: int
) -> None:
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder) / "grids"
        shutil.copytree(pristine, root)
        path = root / relpath
        _flip(path, int(position * path.stat().st_size), mask)
        assert relpath in _files(validate_dataset(root))


def test_a_missing_file(tiny: Path) -> None:
    (tiny / "frames" / "S02.npz").unlink()
    assert validate_dataset(tiny) == [
        Problem("frames/S02.npz", "is missing: listed in dataset.json but not on disk")
    ]


def test_an_extra_file(tiny: Path) -> None:
    (tiny / "frames" / "S03.npz").write_bytes(b"x")
    (tiny / "notes.txt").write_text("hello")
    problems = validate_dataset(tiny)
    assert _files(problems) == {"frames/S03.npz", "notes.txt"}
    assert all("unexpected" in p.message for p in problems)


def test_a_missing_manifest(tiny: Path) -> None:
    (tiny / "dataset.json").unlink()
    [problem] = validate_dataset(tiny)
    assert problem.file == "dataset.json"
    assert "has no dataset.json" in problem.message


def test_frames_of_the_wrong_shape(tiny: Path) -> None:
    np.savez(tiny / "frames" / "S01.npz", frames=np.zeros((3, 4, 2, 8, 5), dtype=np.uint8))
    rewrite_manifest(tiny)
    assert validate_dataset(tiny) == [
        Problem("frames/S01.npz", "holds uint8 (3, 4, 2, 8, 5), expected uint8 (3, 4, 2, 8, 6)")
    ]


def test_frames_of_the_wrong_dtype_name_and_compression(tiny: Path) -> None:
    np.savez_compressed(tiny / "frames" / "S01.npz", pixels=np.zeros((3, 4, 2, 8, 6), dtype=np.uint16))
    np.savez_compressed(tiny / "frames" / "S02.npz", frames=np.zeros((3, 4, 2, 8, 6), dtype=np.uint16))
    rewrite_manifest(tiny)
    messages = [str(p) for p in validate_dataset(tiny)]
    assert messages[0].startswith("frames/S01.npz: '")
    assert messages[0].endswith("has no 'frames' array")
    assert "frames/S02.npz: holds uint16 (3, 4, 2, 8, 6), expected uint8 (3, 4, 2, 8, 6)" in messages
    assert "frames/S02.npz: is compressed or Fortran-ordered: it cannot be memory-mapped" in messages


def _rewrite_table(root: Path, name: str, edit: Any) -> None:
    table = pq.read_table(root / f"{name}.parquet")
    pq.write_table(edit(table), root / f"{name}.parquet")
    rewrite_manifest(root)


def test_a_table_with_a_missing_bin(tiny: Path) -> None:
    _rewrite_table(tiny, "bins", lambda t: t.slice(1))
    assert [str(p) for p in validate_dataset(tiny)] == [
        "bins.parquet: subject 'S01' has 11 rows, expected 12 (row x col)"
    ]


def test_a_table_with_duplicate_and_out_of_range_slots(tiny: Path) -> None:
    def edit(table: pa.Table) -> pa.Table:
        slots = table.column("slot").to_pylist()
        slots[0], slots[2] = 1, 5
        return table.set_column(3, table.schema.field("slot"), pa.array(slots, pa.int8()))

    _rewrite_table(tiny, "frames", edit)
    messages = [str(p) for p in validate_dataset(tiny)]
    assert (
        "frames.parquet: 1 row(s) have slot outside 0..1, e.g. subject_id=S01, row=0, col=1, slot=5"
        in messages
    )
    assert any("1 duplicate ('subject_id', 'row', 'col', 'slot')" in m for m in messages)


def test_a_table_with_the_wrong_types(tiny: Path) -> None:
    _rewrite_table(tiny, "bins", lambda t: t.set_column(1, "row", t.column("row").cast(pa.float64())))
    messages = [str(p) for p in validate_dataset(tiny)]
    assert "bins.parquet: column 'row' is double, expected int16" in messages


def test_subjects_that_disagree_with_the_manifest(tiny: Path) -> None:
    def edit(manifest: dict[str, Any]) -> None:
        manifest["subjects"] = ["S01"]
        del manifest["provenance"]["S02"]

    (tiny / "frames" / "S02.npz").unlink()
    rewrite_manifest(tiny, edit)
    messages = {str(p) for p in validate_dataset(tiny)}
    assert "subjects.parquet: has rows for subject 'S02', which dataset.json does not list" in messages
    assert "bins.parquet: has rows for subject 'S02', which dataset.json does not list" in messages


def test_a_wrong_dataset_version(tiny: Path) -> None:
    path = tiny / "dataset.json"
    manifest = json.loads(path.read_text())
    manifest["dataset_version"] = "0" * 64
    manifest["manifest_sha256"] = hash_manifest(manifest)
    path.write_text(dump_manifest(manifest))
    messages = {str(p) for p in validate_dataset(tiny)}
    assert messages == {
        "dataset.json: dataset_version is not the content hash of the files it lists",
        "dataset.json: the last history entry's version is not dataset_version",
    }


def test_several_problems_are_reported_at_once(tiny: Path) -> None:
    _flip(tiny / "frames" / "S01.npz", 500)
    (tiny / "bins.parquet").unlink()
    (tiny / "stray.bin").write_bytes(b"?")
    manifest = (tiny / "dataset.json").read_text()
    (tiny / "dataset.json").write_text(manifest.replace('"preset": "test"', '"preset": "tesT"'))
    files = _files(validate_dataset(tiny))
    assert {"frames/S01.npz", "bins.parquet", "stray.bin", "dataset.json"} <= files


_JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-3, 3)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=4),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=3),
    max_leaves=6,
)
_MANIFEST_PATHS = [
    ("dataset_version",),
    ("grid",),
    ("grid", "rows"),
    ("frame",),
    ("frame", "width"),
    ("subjects",),
    ("files",),
    ("files", "bins.parquet"),
    ("provenance",),
    ("provenance", "S01"),
    ("history",),
    ("conventions",),
    ("manifest_sha256",),
]


@settings(max_examples=40, deadline=None)
@given(where=st.sampled_from(_MANIFEST_PATHS), value=_JSON_VALUES)
def test_a_mangled_manifest_is_reported_never_crashes(
    pristine: Path, where: tuple[str, ...], value: object
) -> None:
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder) / "grids"
        shutil.copytree(pristine, root)
        manifest = json.loads((root / "dataset.json").read_text())
        section = manifest
        for key in where[:-1]:
            section = section[key]
        # A value equal to the one there (the fixture's grid has 3 rows) mangles nothing.
        assume(json.dumps(section.get(where[-1]), sort_keys=True) != json.dumps(value, sort_keys=True))
        section[where[-1]] = value
        (root / "dataset.json").write_text(dump_manifest(manifest))
        assert "dataset.json" in _files(validate_dataset(root))
