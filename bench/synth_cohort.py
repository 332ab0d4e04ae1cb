"""Benchmark: how long `sacrum-data synth` takes for a whole cohort on this machine.

    .venv/bin/python bench/synth_cohort.py --subjects 34 --preset paper --out /tmp/bench-cohort

Prints wall time, frames per second and disk use, and writes them as JSON beside the cohort.
The figures and the machine they came from belong in docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import time
from pathlib import Path

from sacrum_data.synth.cohort import synthesize_cohort
from sacrum_data.synth.formats import PoseContainer, VideoCodec
from sacrum_data.synth.presets import get_preset
from sacrum_data.synth.subject import SynthOptions


def main() -> None:
    """Run the benchmark with the command line's settings."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--subjects", type=int, default=34)
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--codec", default="h264", choices=[c.value for c in VideoCodec])
    parser.add_argument("--container", default="mcap", choices=[c.value for c in PoseContainer])
    parser.add_argument("--jobs", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("bench/out/cohort"))
    args = parser.parse_args()

    shutil.rmtree(args.out, ignore_errors=True)
    options = SynthOptions(get_preset(args.preset), PoseContainer(args.container), VideoCodec(args.codec))
    started = time.perf_counter()
    result = synthesize_cohort(args.out, args.subjects, args.seed, options, jobs=args.jobs or None)
    wall_s = time.perf_counter() - started
    frames = sum(s.n_frames for s in result.subjects)
    size = sum(f.stat().st_size for f in args.out.rglob("*") if f.is_file())
    record = {
        "subjects": args.subjects,
        "preset": args.preset,
        "codec": args.codec,
        "container": args.container,
        "jobs": args.jobs or os.cpu_count(),
        "wall_s": round(wall_s, 1),
        "frames": frames,
        "frames_per_s": round(frames / wall_s, 1),
        "s_per_subject_per_core": round(wall_s * (args.jobs or os.cpu_count() or 1) / args.subjects, 2),
        "disk_mb": round(size / 2**20, 1),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}",
    }
    (args.out / "_truth" / "benchmark.json").write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
