"""sacrum_train: the batched grid environment, the agents of Hase et al. (2020) and their evaluation."""

from sacrum_data import __version__

__all__ = ["__version__"]
