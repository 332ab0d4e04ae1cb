"""The labelling page's JSON API: the subjects, one subject's grid with the model's suggestion, and saves.

A save labels a whole subject. When the page says the subject's suggestions were accepted, the bins
that still agree with the suggestion keep `source: model` with the run id and threshold (the server's
own table decides which bins agree, not the client); the bins the annotator changed are `manual`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from http import HTTPStatus
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from sacrum_data.dataset import Dataset, StaleVersionError
from sacrum_data.errors import SacrumDataError
from sacrum_data.labels.bins import subject_labels
from sacrum_data.labels.edits import write_labels
from sacrum_data.labels.records import LabelSource, Stamp
from sacrum_data.labels.suggestions import UNCERTAIN_HIGH, UNCERTAIN_LOW, Suggestions, accepted_stamps

if TYPE_CHECKING:
    from sacrum_data.labels.page.server import LabelServer

logger = logging.getLogger(__name__)

MAX_ANNOTATOR_CHARS = 64
"""The longest annotator name a save may give (it is stored with every label and shown by `info`)."""
ORDER = (
    "mean binary entropy of P(sacrum) over the bins, most uncertain first; "
    f"uncertain bins: P in ({UNCERTAIN_LOW}, {UNCERTAIN_HIGH})"
)
"""How the page orders subjects when it has suggestions (shown on the page)."""


class ApiError(Exception):
    """An API request refused: its HTTP status and a message for the page."""

    def __init__(self, status: HTTPStatus, message: str) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class SaveRequest:
    """A save as the page sent it, checked."""

    subject_id: str
    base_version: str
    sacrum_bins: list[tuple[int, int]]
    annotator: str | None
    accepted: bool
    """The page started the subject's labels from its suggestions ("accept suggestions")."""


def _label_state(bins: pd.DataFrame) -> str:
    labelled = int(bins.is_sacrum.notna().sum())
    return "unlabelled" if labelled == 0 else "labelled" if labelled == len(bins) else "partial"


def subjects_payload(dataset: Dataset, suggestions: Suggestions | None = None) -> dict[str, Any]:
    """GET /api/subjects: every subject with its label state, counts and (with suggestions) uncertainty,
    and the dataset version; with suggestions, the most uncertain subject first (`ORDER`)."""
    bins = dataset.bins
    subjects: list[dict[str, Any]] = []
    uncertainty: dict[str, float | None] = {}
    for sid in dataset.subject_ids:
        mine = bins[bins.subject_id == sid]
        found = suggestions.current(dataset, sid) if suggestions is not None else None
        uncertainty[sid] = None if found is None else found.entropy_bits
        subjects.append(
            {
                "id": sid,
                "state": _label_state(mine),
                "n_bins": len(mine),
                "n_labelled": int(mine.is_sacrum.notna().sum()),
                "n_sacrum": int(mine.is_sacrum.fillna(False).astype(bool).sum()),
                "uncertainty": None if found is None else round(found.entropy_bits, 4),
                "n_uncertain": None if found is None else found.n_uncertain,
            }
        )
    model = None
    if suggestions is not None:
        subjects.sort(key=lambda s: (uncertainty[s["id"]] is None, -(uncertainty[s["id"]] or 0.0), s["id"]))
        model = {"run_id": suggestions.model.run_id, "threshold": suggestions.model.threshold, "order": ORDER}
    return {"version": dataset.version, "subjects": subjects, "suggestions": model}


def subject_payload(
    dataset: Dataset, subject_id: str, suggestions: Suggestions | None = None
) -> dict[str, Any]:
    """GET /api/subject/<id>: the grid and frame shape, the sacrum and labelled bins, whether they came
    from the model, the suggestion (P(sacrum) per bin, the suggested bins) and the dataset version."""
    if subject_id not in dataset.subject_ids:
        raise ApiError(HTTPStatus.NOT_FOUND, f"No subject '{subject_id}' in '{dataset.root}'.")
    bins = dataset.bins
    mine = bins[bins.subject_id == subject_id]
    labelled = mine[mine.is_sacrum.notna()]
    sacrum = labelled[labelled.is_sacrum.astype(bool)]
    rows, cols, k = dataset.grid_shape
    found = suggestions.current(dataset, subject_id) if suggestions is not None else None
    suggestion = None
    if found is not None and suggestions is not None:
        threshold = suggestions.model.threshold
        suggestion = {
            "run_id": suggestions.model.run_id,
            "threshold": threshold,
            "p_sacrum": [[round(float(p), 4) for p in row] for row in found.probability],
            "sacrum_bins": [list(b) for b in found.sacrum_bins(threshold)],
            "uncertainty": round(found.entropy_bits, 4),
            "n_uncertain": found.n_uncertain,
        }
    height, width = dataset.frame_shape[:2]
    return {
        "id": subject_id,
        "version": dataset.version,
        "rows": rows,
        "cols": cols,
        "frames_per_bin": k,
        "frame_height": height,
        "frame_width": width,
        "state": _label_state(mine),
        "sacrum_bins": [[int(r), int(c)] for r, c in zip(sacrum.row, sacrum.col, strict=True)],
        "n_labelled": len(labelled),
        "accepted": bool((labelled.label_source == str(LabelSource.MODEL)).any()),
        "suggestion": suggestion,
    }


def parse_save(body: Any) -> SaveRequest:
    """The save of a POST /api/labels body, every problem named (400)."""
    if not isinstance(body, dict):
        raise ApiError(HTTPStatus.BAD_REQUEST, "The body must be a JSON object.")
    subject, base, bins, annotator = (
        body.get(k) for k in ("subject", "base_version", "sacrum_bins", "annotator")
    )
    accepted = body.get("accepted", False)
    problems = []
    if not isinstance(subject, str):
        problems.append("'subject' must be a string")
    if not isinstance(base, str):
        problems.append("'base_version' must be a string")
    if not isinstance(accepted, bool):
        problems.append("'accepted' must be true or false")
    if annotator is not None and not (isinstance(annotator, str) and annotator.strip()):
        problems.append("'annotator' must be a non-empty string or null")
    elif isinstance(annotator, str) and len(annotator.strip()) > MAX_ANNOTATOR_CHARS:
        problems.append(f"'annotator' must be at most {MAX_ANNOTATOR_CHARS} characters")
    elif isinstance(annotator, str) and not annotator.isprintable():
        problems.append("'annotator' must hold no control characters")
    pairs: list[tuple[int, int]] = []
    if not isinstance(bins, list):
        problems.append("'sacrum_bins' must be a list of [row, col]")
    else:
        for item in bins:
            if isinstance(item, list) and len(item) == 2 and all(type(v) is int for v in item):
                pairs.append((item[0], item[1]))
            else:
                problems.append(f"bin {item!r} is not [row, col]")
    if problems or not isinstance(subject, str) or not isinstance(base, str):
        raise ApiError(HTTPStatus.BAD_REQUEST, "Cannot save: " + "; ".join(problems[:5]) + ".")
    name = annotator.strip() if isinstance(annotator, str) else None
    return SaveRequest(subject, base, pairs, name, accepted is True)


def _stale_message(root: Path, current: str, base: str) -> str:
    return (
        f"Not saved: '{root}' changed since this page read it (now at version {current[:12]}, the page "
        f"at {base[:12]}; another tab or a re-ingest wrote in between). Your edits are still on the page: "
        "note them, reload the subject, and redo them."
    )


def _stamps(server: LabelServer, dataset: Dataset, save: SaveRequest, labels: Any) -> Stamp | list[Stamp]:
    """The save's stamp: manual, or per bin model / manual when the suggestions were accepted."""
    manual = Stamp.now(LabelSource.MANUAL, save.annotator or server.annotator)
    if not save.accepted:
        return manual
    suggestions = server.suggestions
    found = suggestions.current(dataset, save.subject_id) if suggestions is not None else None
    if suggestions is None or found is None:
        raise ApiError(
            HTTPStatus.BAD_REQUEST, f"Not saved: no suggestions for '{save.subject_id}' to accept."
        )
    model = Stamp(LabelSource.MODEL, manual.annotator, manual.labelled_at, suggestions.model)
    return accepted_stamps(labels, found, suggestions.model.threshold, manual, model)


def save_labels(server: LabelServer, body: Any) -> dict[str, Any]:
    """POST /api/labels: one subject's sacrum bins (every other bin: not sacrum) in one new version."""
    save = parse_save(body)
    subject_id = save.subject_id
    with server.write_lock:
        dataset = server.dataset()
        if dataset.version != save.base_version:
            raise ApiError(
                HTTPStatus.CONFLICT, _stale_message(server.root, dataset.version, save.base_version)
            )
        if subject_id not in dataset.subject_ids:
            raise ApiError(HTTPStatus.NOT_FOUND, f"No subject '{subject_id}' in '{dataset.root}'.")
        try:
            labels = subject_labels(dataset, subject_id, save.sacrum_bins)
            stamp = _stamps(server, dataset, save, labels)
            parameters = {
                "mode": "page",
                "subject": subject_id,
                "bins": [list(b) for b in sorted(set(save.sacrum_bins))],
            }
            result = write_labels(dataset, labels, stamp, parameters=parameters)
        except StaleVersionError as exc:
            raise ApiError(HTTPStatus.CONFLICT, f"Not saved: {exc}") from exc
        except SacrumDataError as exc:
            raise ApiError(HTTPStatus.BAD_REQUEST, f"Not saved: {exc}") from exc
    logger.info("saved %s: %d sacrum bins, version %s", subject_id, result.n_sacrum, result.version[:12])
    return {
        "version": result.version,
        "parent_version": result.parent_version,
        "subject": subject_id,
        "n_sacrum": result.n_sacrum,
        "n_by_model": result.n_by_model,
        "annotator": result.stamp.annotator,
    }
