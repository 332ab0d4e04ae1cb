"""`sacrum-train`: the console script exists and reports its device."""

from typer.testing import CliRunner

from sacrum_train.cli import app

runner = CliRunner()


def test_help_and_device() -> None:
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    assert "Usage" in result.output
    result = runner.invoke(app, ["device"])
    assert result.exit_code == 0
    assert "device: cpu" in result.output or "device: cuda" in result.output
