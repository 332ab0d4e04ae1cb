"""The errors sacrum_data raises for bad input: one base class, a few specific kinds."""


class SacrumDataError(Exception):
    """Base of every error that sacrum_data raises for bad input or configuration.

    The CLI catches this class only: its message is printed as one line and the exit code is 1.
    """


class ConfigError(SacrumDataError, ValueError):
    """An option, preset or session.yaml value is invalid."""


class RecordingError(SacrumDataError):
    """A raw recording (video, bag, sidecar) cannot be read or does not hold what is needed."""


class SyncError(SacrumDataError):
    """Video frames and robot poses cannot be aligned in time with enough confidence."""


class DatasetFormatError(SacrumDataError):
    """A dataset on disk does not match the format it claims."""


class SweepError(SacrumDataError):
    """The sweeps found in a pose track do not match what was expected."""


class GridError(SacrumDataError):
    """Bins cannot be filled with the frames they need."""
