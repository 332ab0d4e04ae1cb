"""Labels: sacrum bins (edits, CSV, truth, model suggestions, provenance), splits, contact sheets, the page.

The names other packages use are here; the labelling page is `sacrum_data.labels.page`. The
semantics are in docs/labels.md.
"""

from sacrum_data.errors import LabelError, SheetError, SplitError
from sacrum_data.labels.bins import subject_labels
from sacrum_data.labels.csv import CSV_COLUMNS, EXPORT_COLUMNS, export_labels, read_labels_csv
from sacrum_data.labels.edits import (
    LabelMode,
    LabelRequest,
    LabelResult,
    label_dataset,
    parse_bin_list,
    write_labels,
)
from sacrum_data.labels.overview import DatasetOverview, SubjectOverview, describe_dataset
from sacrum_data.labels.provenance import LabelProvenance, LabelTotals, count_labels, summarize_labels
from sacrum_data.labels.records import BinLabel, LabelSource, ModelRef, Stamp
from sacrum_data.labels.sheet import SheetConfig, SheetInfo, render_sheet, write_sheet
from sacrum_data.labels.splits import SplitRequest, SplitResult, parse_subject_choice, split_dataset
from sacrum_data.labels.suggestions import (
    PREDICTION_COLUMNS,
    PREDICTIONS_DIR,
    SubjectSuggestion,
    Suggestions,
    accepted_labels,
    read_suggestions,
)
from sacrum_data.labels.truth import TRUTH_ANNOTATOR, read_truth_labels

__all__ = [
    "CSV_COLUMNS",
    "EXPORT_COLUMNS",
    "PREDICTIONS_DIR",
    "PREDICTION_COLUMNS",
    "TRUTH_ANNOTATOR",
    "BinLabel",
    "DatasetOverview",
    "LabelError",
    "LabelMode",
    "LabelProvenance",
    "LabelRequest",
    "LabelResult",
    "LabelSource",
    "LabelTotals",
    "ModelRef",
    "SheetConfig",
    "SheetError",
    "SheetInfo",
    "SplitError",
    "SplitRequest",
    "SplitResult",
    "Stamp",
    "SubjectOverview",
    "SubjectSuggestion",
    "Suggestions",
    "accepted_labels",
    "count_labels",
    "describe_dataset",
    "export_labels",
    "label_dataset",
    "parse_bin_list",
    "parse_subject_choice",
    "read_labels_csv",
    "read_suggestions",
    "read_truth_labels",
    "render_sheet",
    "split_dataset",
    "subject_labels",
    "summarize_labels",
    "write_labels",
    "write_sheet",
]
