"""sacrum_data: from robot-tracked ultrasound recordings to versioned grid datasets."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("sacrum-nav")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
