"""sacrum_data: from robot-tracked ultrasound recordings to versioned grid datasets."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

try:
    __version__ = version("sacrum-nav")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

if TYPE_CHECKING:
    from sacrum_data.dataset import Dataset, open_dataset

__all__ = ["Dataset", "__version__", "open_dataset"]


def __getattr__(name: str) -> Any:
    """`sacrum_data.open_dataset` without importing pyarrow for every `import sacrum_data` (CLI --help)."""
    if name in ("open_dataset", "Dataset"):
        from sacrum_data import dataset

        return getattr(dataset, name)
    raise AttributeError(f"module 'sacrum_data' has no attribute {name!r}")
