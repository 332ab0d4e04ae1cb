"""Benchmark: peak memory of a whole `sacrum-data ingest -j 2` process tree against the cohort's size.

    .venv/bin/python bench/ingest_memory.py SOURCE_RAW --subjects 34 150 --out /tmp/mem-bench

For each count N, makes OUT/raw-N with N subject folders S001.. that are symbolic links to SOURCE_RAW's
subjects in turn (the same recordings under other ids), runs `sacrum-data ingest OUT/raw-N --out
OUT/grids-N -q -j JOBS` and samples /proc every 0.2 s: the sum of VmRSS (and of Pss, which shares
pages fairly) over the ingest process and all its descendants (workers, the resource tracker), and the
parent's own VmRSS; and the largest VmHWM (peak RSS) seen of a single process; and the load average
before and after. The peaks of the tree and of the parent are also given for each quarter of the run's
wall time (`*_by_quarter`): subjects are ingested at an even pace, so a tree that grows with the count
of subjects done shows as rising quarters, one that does not as flat ones. The grids
are deleted after each count unless --keep. `--pythonpath DIR` runs the sacrum_data found in DIR (e.g.
an export of an older commit) instead of this tree's.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


def _children_of() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        parent = int(stat[stat.rindex(")") + 2 :].split()[1])
        tree.setdefault(parent, []).append(int(entry.name))
    return tree


def _tree(pid: int) -> list[int]:
    tree, found, todo = _children_of(), [], [pid]
    while todo:
        current = todo.pop()
        found.append(current)
        todo += tree.get(current, [])
    return found


def _kib(pid: int, path: str, key: str) -> int:
    try:
        for line in Path(f"/proc/{pid}/{path}").read_text().splitlines():
            if line.startswith(key):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def measure(raw: Path, grids: Path, jobs: int, pythonpath: Path | None) -> dict[str, Any]:
    """Run one ingest; peak tree RSS and PSS, peak parent RSS (MiB), wall time and the exit code."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    command = [sys.executable, "-P", "-c", "from sacrum_data.cli import main; main()"]  # -P: no cwd first
    command += ["ingest", str(raw), "--out", str(grids), "-q", "-j", str(jobs)]
    started, load_before = time.perf_counter(), os.getloadavg()
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak_pss = largest = 0
    most_processes = 0
    samples: list[tuple[float, int, int]] = []  # (seconds, tree RSS, parent RSS)
    while process.poll() is None:
        pids = _tree(process.pid)
        most_processes = max(most_processes, len(pids))
        tree_rss = sum(_kib(p, "status", "VmRSS:") for p in pids)
        samples.append((time.perf_counter() - started, tree_rss, _kib(process.pid, "status", "VmRSS:")))
        peak_pss = max(peak_pss, sum(_kib(p, "smaps_rollup", "Pss:") for p in pids))
        largest = max([largest, *(_kib(p, "status", "VmHWM:") for p in pids)])
        time.sleep(0.2)
    wall_s = time.perf_counter() - started
    quarters = [[s for s in samples if int(4 * s[0] / wall_s) == q] for q in range(4)]
    stderr = process.stderr.read().decode() if process.stderr else ""
    return {
        "exit_code": process.returncode,
        "wall_s": round(wall_s, 1),
        "tree_rss_mib": round(max((s[1] for s in samples), default=0) / 1024),
        "tree_pss_mib": round(peak_pss / 1024),
        "parent_rss_mib": round(max((s[2] for s in samples), default=0) / 1024),
        "tree_rss_mib_by_quarter": [round(max((s[1] for s in q), default=0) / 1024) for q in quarters],
        "parent_rss_mib_by_quarter": [round(max((s[2] for s in q), default=0) / 1024) for q in quarters],
        "largest_process_hwm_mib": round(largest / 1024),
        "processes": most_processes,
        "load_average_before_after": [round(x, 1) for x in (*load_before, *os.getloadavg())],
        "stderr_tail": stderr[-500:],
    }


def make_cohort(source: Path, raw: Path, n_subjects: int) -> None:
    """`n_subjects` folders S001.. in `raw`, each a symbolic link to one of `source`'s subjects in turn."""
    subjects = sorted(p for p in source.iterdir() if p.is_dir() and not p.name.startswith((".", "_")))
    raw.mkdir(parents=True, exist_ok=True)
    for i in range(n_subjects):
        link = raw / f"S{i + 1:03d}"
        if not link.exists():
            link.symlink_to(subjects[i % len(subjects)].resolve(), target_is_directory=True)


def main() -> None:
    """Run the benchmark for each subject count given."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("source", type=Path, help="A raw cohort whose subjects are repeated.")
    parser.add_argument("--subjects", type=int, nargs="+", default=[34, 150])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--pythonpath", type=Path, help="Run the sacrum_data found here.")
    parser.add_argument("--keep", action="store_true", help="Keep the grids.")
    parser.add_argument("--json", type=Path, help="Also write the figures here.")
    args = parser.parse_args()
    results = []
    for n in args.subjects:
        raw, grids = args.out / f"raw-{n}", args.out / f"grids-{n}"
        make_cohort(args.source, raw, n)
        shutil.rmtree(grids, ignore_errors=True)
        figures = {"subjects": n, **measure(raw, grids, args.jobs, args.pythonpath)}
        if not args.keep:
            shutil.rmtree(grids, ignore_errors=True)
        results.append(figures)
        print(json.dumps(figures), flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
