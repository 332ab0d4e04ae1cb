"""The image-motion clock's signal helpers: the same numbers as the scipy functions they replace."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.fft
from scipy.ndimage import median_filter
from scipy.signal import correlate

from sacrum_data.ingest.clock.motion import cross_correlation, median_of_5, next_fast_len


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6, 17, 1000, 6758])
def test_the_running_median_is_scipys(n: int) -> None:
    rng = np.random.default_rng(n)
    for values in (rng.random(n) * 10, np.round(rng.random(n) * 3), np.zeros(n)):
        expected = median_filter(values, size=5, mode="nearest")
        np.testing.assert_array_equal(median_of_5(values), expected)


@pytest.mark.parametrize(
    ("n_image", "n_robot"), [(1, 1), (1, 7), (9, 1), (5, 8), (1000, 700), (46113, 39012)]
)
def test_the_correlation_is_scipys_bit_for_bit(n_image: int, n_robot: int) -> None:
    rng = np.random.default_rng(n_image + n_robot)
    image = rng.random(n_image) - 0.5
    robot = (rng.random(n_robot) > 0.4).astype(np.float64)
    robot -= robot.mean()
    expected = correlate(image, robot, mode="full", method="fft")
    got = cross_correlation(image, robot)
    assert got.shape == expected.shape
    np.testing.assert_array_equal(got, expected)


def test_the_fast_lengths_are_scipys() -> None:
    lengths = [*range(1, 5000), 46113 + 39012 - 1, 2**20 + 1, 3**12 - 7]
    assert [next_fast_len(n) for n in lengths] == [scipy.fft.next_fast_len(n, True) for n in lengths]


def test_the_clock_does_not_import_scipy_signal_ndimage_or_fft() -> None:
    code = (
        "import sys; import sacrum_data.ingest.pipeline; "
        "print(sorted(m for m in ('scipy.signal', 'scipy.ndimage', 'scipy.stats', 'scipy.fft') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
