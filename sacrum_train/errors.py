"""The errors sacrum_train raises for bad input: one base class, a few specific kinds."""

from sacrum_data.errors import SacrumDataError


class SacrumTrainError(SacrumDataError):
    """Base of every error that sacrum_train raises for bad input or configuration.

    It subclasses SacrumDataError so that one handler in each CLI catches both packages' errors: the
    message is printed as one line and the exit code is 1.
    """


class TrainDataError(SacrumTrainError, ValueError):
    """A dataset cannot be trained on: labels, split or goal bins are missing."""


class CheckpointError(SacrumTrainError):
    """A checkpoint or run folder cannot be read or does not fit the model or the dataset."""


class TrainConfigError(SacrumTrainError, ValueError):
    """A training option or config file value is invalid."""
