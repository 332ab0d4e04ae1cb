"""Benchmark: limited-range luma stretched to full range, ingest's way against a table look-up.

    .venv/bin/python bench/luma_stretch.py [--repeat 3000]

One 290 x 520 crop of an 800 x 600 luma plane (the size of a `paper` subject's ultrasound region), a
strided view as the decoder hands it over, OpenCV on one thread as during ingest's decode. Prints the
milliseconds per crop of `cv2.LUT` with the level table and of `stretch_limited_range`, in one run, and
checks that both give the same pixels.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import cv2
import numpy as np

from sacrum_data.sources.pixels import limited_to_full_levels, stretch_limited_range


def per_call_ms(call: Callable[[], object], repeat: int) -> float:
    call()
    start = time.perf_counter()
    for _ in range(repeat):
        call()
    return (time.perf_counter() - start) / repeat * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3000)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    plane = np.random.default_rng(0).integers(16, 236, (600, 832), dtype=np.uint8)
    crop = plane[100:390, 140:660]
    levels = limited_to_full_levels()
    if not np.array_equal(cv2.LUT(crop, levels), stretch_limited_range(crop)):
        raise SystemExit("the stretch and the table differ")
    table = per_call_ms(lambda: cv2.LUT(crop, levels), args.repeat)
    stretch = per_call_ms(lambda: stretch_limited_range(crop), args.repeat)
    ratio = stretch / table
    print(f"cv2.LUT {table:.3f} ms, stretch_limited_range {stretch:.3f} ms per crop ({ratio:.2f} x)")


if __name__ == "__main__":
    main()
