"""`sacrum-train navigate`: a trained agent drives a simulated probe over a synthetic cohort, off the grid."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer


def _numbers(text: str, option: str) -> tuple[float, ...]:
    from sacrum_data.errors import ConfigError

    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        values = ()
    if not values or min(values) < 0:
        raise ConfigError(f"{option} must be numbers >= 0 separated by commas, e.g. 0,1,2,5; got '{text}'.")
    return values


def _subjects(text: str | None) -> tuple[int, ...] | None:
    """'4' -> the first four (0..3); 'S02,S05' or '1,4' (ids or indices) -> those."""
    from sacrum_data.errors import ConfigError

    if text is None:
        return None
    words = [w.strip() for w in text.split(",") if w.strip()]
    try:
        if len(words) == 1 and words[0].isdigit():
            return tuple(range(int(words[0])))
        return tuple(int(w[1:]) - 1 if w[:1].upper() == "S" else int(w) for w in words)
    except ValueError:
        raise ConfigError(f"--subjects takes a count (4) or ids (S02,S05); got '{text}'.") from None


def _figure(value: float | None) -> str:
    return "nan" if value is None else f"{value:.3f}"


def _show(document: dict[str, Any], out: Path) -> None:
    """The figures per policy and noise level, the grid's beside them, where the files are."""
    for row in document["noise"]:
        typer.echo(
            f"{row['policy']}, noise {row['noise_mm']:g} mm / {row['noise_deg']:g} deg: reachability "
            f"{_figure(row['reachability_mean'])}, correctness {_figure(row['correctness_mean'])} "
            f"({row['runs']} runs)"
        )
    grid = document["grid"]
    if grid is not None:
        summary = grid["summary"]
        typer.echo(
            f"grid, same subjects: reachability {_figure(summary['reachability_mean'])}, "
            f"correctness {_figure(summary['correctness_mean'])}"
        )
    else:
        typer.echo(f"no grid figures: {document['grid_note']}")
    typer.echo(f"files in {out}")


def navigate(
    run: Annotated[Path, typer.Argument(help="A trained run folder (cnn, v-dqn, m-dqn or ms-dqn).")],
    synth_seed: Annotated[int, typer.Option(help="The cohort's seed (sacrum-data synth --seed).")],
    preset: Annotated[str, typer.Option(help="The cohort's preset (sacrum-data synth --preset).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the figures, tables and pictures.")],
    subjects: Annotated[
        str | None,
        typer.Option(
            help="A count (first N) or ids, e.g. S31,S32 (default: the run's test subjects when its "
            "dataset is this cohort, else S01-S04)."
        ),
    ] = None,
    split: Annotated[str | None, typer.Option(help="Navigate this split of the run's dataset.")] = None,
    noise_mm: Annotated[
        str, typer.Option(help="Positioning-noise levels: translation SD in mm.")
    ] = "0,1,2,5",
    deg_per_mm: Annotated[float, typer.Option(help="Rotation SD of a level: degrees per mm of noise.")] = 1.0,
    drift_mm: Annotated[
        float, typer.Option(help="Patient motion: drift per action in mm (0: lies still).")
    ] = 0.0,
    starts_per_bin: Annotated[int, typer.Option(help="Start poses drawn inside each of the 165 bins.")] = 1,
    max_actions: Annotated[int, typer.Option(help="Actions per run at most (the paper: 20).")] = 20,
    seed: Annotated[int, typer.Option(help="Seed of the starts, noise and frame draws.")] = 0,
    oracle: Annotated[bool, typer.Option(help="Drive the truth's oracle beside the agent.")] = True,
    device: Annotated[str, typer.Option(help="auto, cpu or cuda (the renderer runs on the CPU).")] = "cpu",
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress lines.")] = False,
) -> None:
    """Drive a trained agent over synthetic subjects off the grid: continuous poses, positioning noise,
    frames rendered where the probe is; the paper's figures per noise level beside the grid's."""
    from sacrum_data.cli.common import reporting_errors, usage_errors

    with usage_errors():
        from sacrum_data.synth.scene import get_preset

        get_preset(preset)
        levels, chosen = _numbers(noise_mm, "--noise-mm"), _subjects(subjects)
    with reporting_errors():
        from sacrum_train.navigate import NavigateSettings
        from sacrum_train.offgrid import NavigateRequest, navigate_run

        request = NavigateRequest(
            run=run,
            preset=preset,
            synth_seed=synth_seed,
            out=out,
            subjects=chosen,
            split=split,
            noise_mm=levels,
            deg_per_mm=deg_per_mm,
            drift_mm=drift_mm,
            settings=NavigateSettings(max_actions, starts_per_bin, seed),
            oracle=oracle,
            device=device,
        )
        document = navigate_run(request, None if quiet else lambda line: typer.echo(f"  {line}", err=True))
    _show(document, out)


def register(app: typer.Typer) -> None:
    """Add the command to the sacrum-train app."""
    app.command("navigate", no_args_is_help=True)(navigate)
