"""The labelling page with a model's suggestions, and its layout: the JSON API over HTTP, then the page in
a headless Chromium (the whole 11 x 15 grid on screen at 1280 x 800; overlay, outline, accept, save)."""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from sacrum_data.dataset import open_dataset, write_subjects
from sacrum_data.labels import summarize_labels
from sacrum_data.labels.page import LabelServer, PageConfig, start_server
from tests.factories import TOOL_VERSION, build_grid
from tests.integration.test_label_page import CHROMIUM, CHROMIUM_ARGS
from tests.suggestion_tables import RUN_ID, probabilities_with, write_predictions

ROWS, COLS = 11, 15
S01_SACRUM = {(5, 7): 0.97, (5, 8): 0.91, (6, 7): 0.66, (6, 8): 0.35}
"""S01's model: three bins at P >= 0.5 (suggested), one below; every other bin 0.05."""
S02_SACRUM = {(4, 4): 0.52, (4, 5): 0.48, (7, 9): 0.6, (8, 9): 0.4, (2, 2): 0.55}
"""S02's model: five bins near 0.5, the more uncertain subject."""


@pytest.fixture
def grids(tmp_path: Path) -> Path:
    """S01, S02, S03: 11 x 15 bins of 5 frames, 34 x 32 pixels (the stored frame's aspect), unlabelled."""
    root = tmp_path / "grids"
    shape = (ROWS, COLS, 5, 34, 32)
    subjects = [build_grid(sid, seed=i, shape=shape) for i, sid in enumerate(("S01", "S02", "S03"))]
    write_subjects(root, subjects, parameters={"preset": "test"}, tool_version=TOOL_VERSION)
    return root


@pytest.fixture
def table(grids: Path, tmp_path: Path) -> Path:
    """Predictions for S01 and S02 (none for S03)."""
    probabilities = {
        "S01": probabilities_with((ROWS, COLS), S01_SACRUM),
        "S02": probabilities_with((ROWS, COLS), S02_SACRUM),
    }
    return write_predictions(tmp_path / "probs.parquet", grids, probabilities)


@pytest.fixture
def server(grids: Path, table: Path) -> Iterator[LabelServer]:
    running, thread = start_server(grids, PageConfig(annotator="tester", suggest=table))
    yield running
    running.shutdown()
    running.server_close()
    thread.join(5)


def _api(server: LabelServer, path: str, body: Any = None) -> tuple[int, Any]:
    host, port = str(server.server_address[0]), int(server.server_address[1])
    data = None if body is None else json.dumps(body).encode()
    url = f"http://{host}:{port}{path}" + ("" if data is not None else f"?token={server.token}")
    request = urllib.request.Request(url, data=data, headers={"X-Token": server.token})
    try:
        with urllib.request.urlopen(request, timeout=30) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read())


def test_the_api_orders_subjects_by_uncertainty_and_gives_the_suggestion(server: LabelServer) -> None:
    status, listing = _api(server, "/api/subjects")
    assert status == 200
    assert [s["id"] for s in listing["subjects"]] == ["S02", "S01", "S03"]  # S03 has no predictions: last
    assert listing["subjects"][0]["n_uncertain"] == 5
    assert listing["subjects"][2]["uncertainty"] is None
    assert listing["suggestions"]["run_id"] == RUN_ID
    assert "mean binary entropy" in listing["suggestions"]["order"]
    status, subject = _api(server, "/api/subject/S01")
    suggestion = subject["suggestion"]
    assert suggestion["threshold"] == 0.5
    assert sorted(map(tuple, suggestion["sacrum_bins"])) == [(5, 7), (5, 8), (6, 7)]
    assert suggestion["p_sacrum"][5][7] == 0.97
    assert len(suggestion["p_sacrum"]) == ROWS
    assert (subject["frame_height"], subject["frame_width"], subject["accepted"]) == (34, 32, False)
    assert _api(server, "/api/subject/S03")[1]["suggestion"] is None


def test_a_save_of_accepted_suggestions_stamps_each_bin(server: LabelServer, grids: Path) -> None:
    version = open_dataset(grids).version
    body = {"subject": "S01", "base_version": version, "accepted": True}
    status, saved = _api(server, "/api/labels", {**body, "sacrum_bins": [[5, 7], [5, 8], [6, 8]]})
    assert status == 200, saved
    assert saved["n_by_model"] == ROWS * COLS - 2  # (6, 7) taken out, (6, 8) added: manual
    bins = open_dataset(grids).bins
    mine = bins[bins.subject_id == "S01"].set_index(["row", "col"])
    assert sorted(mine.index[mine.label_source == "manual"]) == [(6, 7), (6, 8)]
    assert set(mine.label_annotator) == {"tester"}
    later = {**body, "base_version": saved["version"], "subject": "S03", "sacrum_bins": []}
    status, error = _api(server, "/api/labels", later)
    assert status == 400
    assert "no suggestions for 'S03'" in error["error"]
    status, error = _api(server, "/api/labels", {**body, "accepted": "yes", "sacrum_bins": []})
    assert status == 400
    assert "'accepted' must be true or false" in error["error"]


@pytest.fixture
def browser() -> Iterator[Any]:
    """A headless Chromium (Debian's chromium, launched by Playwright)."""
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium); the browser tests need it")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield launched
        launched.close()


def _outside(page: Any, selector: str) -> list[str]:
    """The elements matching `selector` that do not lie wholly inside the viewport."""
    script = """els => els.filter(e => { const r = e.getBoundingClientRect();
        return r.width === 0 || r.left < 0 || r.top < 0 || r.right > innerWidth || r.bottom > innerHeight; })
        .map(e => e.id || e.tagName)"""
    outside: list[str] = page.eval_on_selector_all(selector, script)
    return outside


@pytest.mark.parametrize(("width", "height"), [(1280, 800), (1920, 1080)])
def test_the_whole_grid_fits_the_window(browser: Any, server: LabelServer, width: int, height: int) -> None:
    from playwright.sync_api import expect

    page = browser.new_page(viewport={"width": width, "height": height})
    page.set_default_timeout(30_000)
    page.goto(server.url)
    expect(page.locator("#grid td")).to_have_count(ROWS * COLS)
    expect(page.locator("#detail-strip img")).to_have_count(5)
    page.wait_for_function("document.querySelector('#detail-frame').naturalWidth > 0")
    assert _outside(page, "#grid td") == []
    assert _outside(page, "#detail-frame, #detail-strip img, #help") == []
    assert page.evaluate("document.documentElement.scrollWidth <= innerWidth")
    thumb = page.eval_on_selector("#bin-0-0 img", "e => e.getBoundingClientRect().height")
    big = page.eval_on_selector("#detail-frame", "e => e.getBoundingClientRect().height")
    assert thumb >= 30  # not shrunk to nothing
    assert big > 3 * thumb  # the selected bin's frame, large
    page.close()


def test_suggestions_are_shown_accepted_edited_and_saved_as_model_labels(
    browser: Any, server: LabelServer, grids: Path
) -> None:
    from playwright.sync_api import expect

    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.set_default_timeout(30_000)
    page.goto(server.url)
    expect(page.locator("#subjects li").first).to_have_attribute("data-id", "S02")  # the most uncertain
    page.click("#subjects li[data-id='S01']")
    expect(page.locator("#subjects li.current")).to_have_attribute("data-id", "S01")
    expect(page.locator("#grid td.suggested")).to_have_count(3)
    suggested = page.eval_on_selector_all("#grid td.suggested", "cells => cells.map(c => c.id)")
    assert sorted(suggested) == ["bin-5-7", "bin-5-8", "bin-6-7"]
    expect(page.locator("#bin-5-7")).to_have_attribute("title", "bin 5,7 · P(sacrum) 0.97")
    heat = page.eval_on_selector("#bin-5-7 .heat", "e => getComputedStyle(e).backgroundColor")
    assert heat.startswith("rgba(230, 30, 30, 0.53")  # 0.55 x 0.97
    cold = page.eval_on_selector("#bin-0-0 .heat", "e => getComputedStyle(e).backgroundColor")
    assert cold.startswith("rgba(230, 30, 30, 0.02")
    assert page.locator("#grid td.sacrum").count() == 0
    page.click("#accept")
    expect(page.locator("#grid td.sacrum")).to_have_count(3)
    page.click("#bin-6-7")  # the person disagrees with one suggested bin ...
    page.click("#bin-6-8")  # ... and adds one the model missed
    page.keyboard.press("s")
    expect(page.locator("#status")).to_have_class("saved")
    expect(page.locator("#status")).to_contain_text(f"3 sacrum bins by tester, {ROWS * COLS - 2} bins as")

    dataset = open_dataset(grids)
    mine = dataset.bins[dataset.bins.subject_id == "S01"].set_index(["row", "col"])
    assert sorted(mine.index[mine.is_sacrum.astype(bool)]) == [(5, 7), (5, 8), (6, 8)]
    assert sorted(mine.index[mine.label_source == "manual"]) == [(6, 7), (6, 8)]
    assert (mine.label_source == "model").sum() == ROWS * COLS - 2
    model = next(p for p in summarize_labels(dataset.bins, dataset.history)["S01"] if p.source == "model")
    assert model.model is not None
    assert (model.model.run_id, model.model.threshold) == (RUN_ID, 0.5)
    assert model.annotator == "tester"
    page.close()


def test_label_suggest_serves_the_page_with_the_suggestions(
    grids: Path, table: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from typer.testing import CliRunner

    from sacrum_data.cli import app

    def interrupted(self: LabelServer, poll_interval: float = 0.5) -> None:
        assert self.suggestions is not None
        raise KeyboardInterrupt

    monkeypatch.setattr(LabelServer, "serve_forever", interrupted)
    result = CliRunner().invoke(app, ["label", str(grids), "--suggest", str(table), "--no-browser"])
    assert result.exit_code == 0, result.output
    assert f"suggestions of model run {RUN_ID} (threshold 0.5) from {table} for 2 subjects" in result.output
    bad = table.with_name("bad.parquet")
    bad.write_bytes(b"not parquet")
    result = CliRunner().invoke(app, ["label", str(grids), "--suggest", str(bad), "--no-browser"])
    assert result.exit_code == 1
    assert result.stderr.startswith("error: Cannot read the predictions table")
    assert len(result.stderr.splitlines()) == 1
