"""Benchmark: the frames an ingest stored against the synthetic truth, per subject.

    .venv/bin/python bench/ingest_truth.py RAW GRIDS

RAW is a cohort made by `sacrum-data synth` (its `_truth/` beside the subjects), GRIDS what
`sacrum-data ingest RAW --out GRIDS` wrote. Printed per subject: the clock method, the share of stored
frames whose true bin is the one they are stored in, and the median distance of their stored positions
from the true ones; then the totals.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from sacrum_data import open_dataset


def main() -> None:
    """Compare every stored frame with its truth and print a table."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("raw", type=Path)
    parser.add_argument("grids", type=Path)
    args = parser.parse_args()
    ds = open_dataset(args.grids)
    subjects = ds.subjects.set_index("subject_id")
    n_frames = n_off = 0
    print(f"{'subject':8} {'method':20} {'in bin':>7} {'off':>4} {'median mm':>9}")
    for sid in ds.subject_ids:
        stored = ds.frames[ds.frames.subject_id == sid]
        truth = pd.read_parquet(args.raw / "_truth" / sid / "frames.parquet").set_index("frame_index")
        truth = truth.loc[stored.source_frame_index.to_numpy()]
        same = (truth.sweep.to_numpy() == stored.row.to_numpy()) & (
            truth.col.to_numpy() == stored.col.to_numpy()
        )
        xyz = ["x_mm", "y_mm", "z_mm"]
        error_mm = np.linalg.norm(stored[xyz].to_numpy() - truth[xyz].to_numpy(), axis=1)
        n_frames, n_off = n_frames + len(same), n_off + int((~same).sum())
        method = str(subjects.loc[sid, "sync_method"])
        print(f"{sid:8} {method:20} {same.mean():7.2%} {int((~same).sum()):4d} {np.median(error_mm):9.2f}")
    print(f"{1 - n_off / n_frames:.2%} of {n_frames} stored frames in their true bin ({n_off} off)")


if __name__ == "__main__":
    main()
