"""Benchmark: ingest of one subject against merely decoding its video, each a fresh process.

    .venv/bin/python bench/ingest_speed.py RAW/S01 [--repeat 2] [--pythonpath DIR] [--json OUT.json]

Alternates, `--repeat` times: decode only (a new Python process that imports PyAV, decodes every frame
to gray and keeps nothing: the floor any ingest of this video stands on), then `sacrum-data ingest` of
a raw folder holding this subject alone (a new process, `-j 1`: inputs hashed, poses read, frames
decoded, clock, bins, the dataset written). Process start and imports count in both. Reports the best
time of each, their ratio, every time measured, the CPU seconds of each (user + system, best of the
runs, and their ratio: less moved by a host's steal time than the wall clock, which the target is
on), the ingest process's peak RSS (`wait4`'s ru_maxrss) and the load average around the run.
`--pythonpath DIR` runs the sacrum_data found in DIR (e.g. an export of an older commit) for the
ingest.

Both run as an installed package does, with its bytecode cached: PYTHONDONTWRITEBYTECODE is dropped and the
ingest's modules are imported once before the first timed run (where it is set, as on our VM, every
process compiled all ~80 modules of sacrum_data again: 0.2-0.45 s of every ingest until session 13).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

DECODE_ONLY = """
import sys
import av
with av.open(sys.argv[1]) as container:
    stream = container.streams.video[0]
    stream.thread_type = "AUTO"
    count = sum(1 for frame in container.decode(stream) if frame.to_ndarray(format="gray") is not None)
print(count)
"""


def timed(command: list[str], env: dict[str, str] | None = None) -> tuple[float, float, int, str]:
    """Run `command` to its end: wall seconds, CPU seconds (user + system, its threads and children
    included), peak RSS (KiB) and its standard output."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        started = time.perf_counter()
        process = subprocess.Popen(command, env=env, stdout=out, stderr=err)
        _, status, usage = os.wait4(process.pid, 0)
        elapsed = time.perf_counter() - started
        process.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        if process.returncode:
            raise SystemExit(f"{command[:5]} failed ({process.returncode}): {err.read().decode()[-2000:]}")
        return elapsed, usage.ru_utime + usage.ru_stime, usage.ru_maxrss, out.read().decode()


def find_video(subject: Path, env: dict[str, str]) -> str:
    """The subject's video as ingest finds it (in the code under test)."""
    code = "import sys; from pathlib import Path; from sacrum_data.ingest.discover import discover_subject"
    code += "; print(discover_subject(Path(sys.argv[1])).frames)"
    return subprocess.run(
        [sys.executable, "-P", "-c", code, str(subject)], env=env, capture_output=True, text=True, check=True
    ).stdout.strip()


def main() -> None:
    """Run the benchmark on the subject folder given on the command line."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("subject", type=Path)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--pythonpath", type=Path, help="Run the sacrum_data found here.")
    parser.add_argument("--json", type=Path, help="Also write the figures here.")
    args = parser.parse_args()
    env = dict(os.environ)
    if args.pythonpath is not None:
        env["PYTHONPATH"] = str(args.pythonpath.resolve())
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    video = find_video(args.subject, env)
    warm = "import sacrum_data.cli, sacrum_data.ingest.pipeline, sacrum_data.sources.poses"
    subprocess.run([sys.executable, "-P", "-c", warm], env=env, check=True)
    load_before = os.getloadavg()
    decode_s: list[float] = []
    ingest_s: list[float] = []
    decode_cpu_s: list[float] = []
    ingest_cpu_s: list[float] = []
    peaks_kib: list[int] = []
    frames = 0
    with tempfile.TemporaryDirectory(prefix="ingest-speed-") as work:
        raw = Path(work) / "raw"
        raw.mkdir()
        (raw / args.subject.name).symlink_to(args.subject.resolve(), target_is_directory=True)
        ingest = [sys.executable, "-P", "-c", "from sacrum_data.cli import main; main()", "ingest"]
        for _ in range(args.repeat):
            seconds, cpu_s, _, out = timed([sys.executable, "-c", DECODE_ONLY, video], env)
            decode_s.append(seconds)
            decode_cpu_s.append(cpu_s)
            frames = int(out)
            grids = Path(work) / "grids"
            seconds, cpu_s, peak, _ = timed([*ingest, str(raw), "--out", str(grids), "-q", "-j", "1"], env)
            ingest_s.append(seconds)
            ingest_cpu_s.append(cpu_s)
            peaks_kib.append(peak)
            shutil.rmtree(grids)
    record: dict[str, Any] = {
        "subject": str(args.subject),
        "pythonpath": str(args.pythonpath) if args.pythonpath else None,
        "frames": frames,
        "decode_only_s": round(min(decode_s), 2),
        "ingest_s": round(min(ingest_s), 2),
        "ratio": round(min(ingest_s) / min(decode_s), 2),
        "decode_runs_s": [round(s, 2) for s in decode_s],
        "ingest_runs_s": [round(s, 2) for s in ingest_s],
        "decode_cpu_s": round(min(decode_cpu_s), 2),
        "ingest_cpu_s": round(min(ingest_cpu_s), 2),
        "cpu_ratio": round(min(ingest_cpu_s) / min(decode_cpu_s), 2),
        "ingest_peak_rss_mib": round(max(peaks_kib) / 1024),
        "load_average_before_after": [round(x, 1) for x in (*load_before, *os.getloadavg())],
    }
    print(json.dumps(record, indent=2))
    if args.json is not None:
        args.json.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
