"""Label records: how a label was given, the stamp (who, when, how) it carries, one bin's label.

The semantics are in docs/labels.md.
"""

from __future__ import annotations

import datetime as dt
import getpass
from dataclasses import dataclass
from enum import StrEnum


class LabelSource(StrEnum):
    """How a label was given (bins.label_source)."""

    MANUAL = "manual"
    """The labelling page."""
    CLI = "cli"
    """`sacrum-data label --set`."""
    CSV = "csv"
    """`sacrum-data label --from labels.csv`."""
    TRUTH = "truth"
    """A synthetic cohort's hidden truth (`--from-truth`)."""
    LEGACY = "legacy"
    """An import of the published data set."""
    MODEL = "model"
    """A trained stop classifier's suggestion, accepted on the page or by `--accept-above`."""


HAND_SOURCES = frozenset({LabelSource.MANUAL, LabelSource.CLI, LabelSource.CSV})
"""The sources that are a person's own judgement of each bin (`info` counts them "by hand")."""


@dataclass(frozen=True)
class ModelRef:
    """The model behind labels of source `model`: its run and the P(sacrum) threshold that made them."""

    run_id: str
    threshold: float


@dataclass(frozen=True)
class Stamp:
    """Who gave labels, when and how; every bin of one run carries the same stamp."""

    source: LabelSource
    annotator: str
    labelled_at: dt.datetime
    """Timezone-aware UTC, microseconds (as stored)."""
    model: ModelRef | None = None
    """Source `model`: the run and threshold (kept in the version's history entry, see provenance)."""

    @classmethod
    def now(cls, source: LabelSource, annotator: str, model: ModelRef | None = None) -> Stamp:
        """A stamp at the current time."""
        return cls(source, annotator, dt.datetime.now(dt.UTC), model)


@dataclass(frozen=True)
class BinLabel:
    """The label of one bin; is_sacrum None = unlabelled."""

    subject_id: str
    row: int
    col: int
    is_sacrum: bool | None


def default_annotator() -> str:
    """The login name, or 'unknown' where there is none (some containers)."""
    try:
        return getpass.getuser()
    except (OSError, KeyError):
        return "unknown"
