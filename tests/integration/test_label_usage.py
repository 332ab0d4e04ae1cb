"""`sacrum-data label` with no mode, or several: a usage error, one line on stderr, exit code 2."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from sacrum_data.cli import app
from tests.factories import read_all_bytes, write_tiny


@pytest.mark.parametrize(
    ("args", "got"),
    [
        (["--subject", "S01"], "--subject S01"),
        (["--subject", "S01", "--set", "1,1", "--clear"], "--set --clear --subject S01"),
        (["--from", "a.csv", "--from-truth", "t"], "--from --from-truth"),
        (["--export", "x.csv", "--from", "a.csv"], "--from --export"),
    ],
)
def test_not_exactly_one_mode_is_one_line_and_exit_2(tmp_path: Path, args: list[str], got: str) -> None:
    grids = tmp_path / "grids"
    write_tiny(grids)
    before = read_all_bytes(grids)
    result = CliRunner().invoke(app, ["label", str(grids), *args])
    assert result.exit_code == 2, result.output
    assert result.stdout == ""
    assert result.stderr == (
        "error: give exactly one of --set, --clear, --from, --export, --from-truth, --accept-above, or none "
        f"of them and no --subject for the labelling page (got {got})\n"
    )
    assert read_all_bytes(grids) == before


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--accept-above", "0.5"],
            "--accept-above labels from the predictions given by --suggest: give both",
        ),
        (["--suggest", "p.parquet", "--set", "1,1", "--subject", "S01"], "not --set"),
        (["--suggest", "p.parquet", "--from-truth", "t"], "not --from-truth"),
    ],
)
def test_suggest_goes_with_the_page_or_accept_above(tmp_path: Path, args: list[str], message: str) -> None:
    grids = tmp_path / "grids"
    write_tiny(grids)
    before = read_all_bytes(grids)
    result = CliRunner().invoke(app, ["label", str(grids), *args])
    assert result.exit_code == 2, result.output
    assert result.stderr.startswith("error: ")
    assert message in result.stderr
    assert len(result.stderr.splitlines()) == 1
    assert read_all_bytes(grids) == before
