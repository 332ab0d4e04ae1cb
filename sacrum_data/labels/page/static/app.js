// The labelling page: one subject's grid at a time; a save sends the subject's sacrum bins.
// With suggestions (sacrum-data label --suggest), each bin shows the model's P(sacrum) as a heat overlay
// and on hover, suggested bins are outlined (dashed), and "accept" takes them as the subject's labels.
"use strict";

const token = new URLSearchParams(location.search).get("token") || "";
const page = {
  subjects: [], states: new Map(), current: null, cursor: [0, 0], hoverTimer: null, suggestions: null,
};

function withToken(path) {
  return path + (path.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(token);
}

async function getJson(path) {
  const response = await fetch(withToken(path));
  const body = await response.json();
  if (!response.ok) throw new Error(body.error || response.statusText);
  return body;
}

function setStatus(kind, text) {
  const status = document.getElementById("status");
  status.className = kind;
  status.textContent = text;
}

function key(row, col) { return row + "," + col; }

function currentState() { return page.states.get(page.current); }

function frameUrl(state, row, col, slot, full) {
  const path = "/api/frame/" + encodeURIComponent(state.id) + "/" + row + "/" + col + "/" + slot + ".png";
  return withToken(path + "?v=" + state.version.slice(0, 12) + (full ? "&full=1" : ""));
}

function probability(state, row, col) {
  return state.suggestion === null ? null : state.suggestion.p_sacrum[row][col];
}

function renderSubjects() {
  const list = document.getElementById("subjects");
  list.replaceChildren();
  for (const subject of page.subjects) {
    const item = document.createElement("li");
    const state = page.states.get(subject.id);
    const dirty = state !== undefined && state.dirty;
    item.dataset.id = subject.id;
    item.className = subject.state + (dirty ? " dirty" : "") + (subject.id === page.current ? " current" : "");
    const label = document.createElement("span");
    label.className = "state";
    label.textContent = dirty ? "unsaved" : subject.state;
    item.append(subject.id);
    if (subject.uncertainty !== null && subject.uncertainty !== undefined) {
      const entropy = document.createElement("span");
      entropy.className = "uncertainty";
      entropy.textContent = subject.uncertainty.toFixed(2);
      item.title = "mean binary entropy " + subject.uncertainty.toFixed(3) + " bits; " + subject.n_uncertain +
        " bins with P(sacrum) in (0.2, 0.8)";
      item.append(entropy);
    }
    item.append(label);
    item.addEventListener("click", () => openSubject(subject.id));
    list.append(item);
  }
}

function cell(row, col) { return document.getElementById("bin-" + row + "-" + col); }

function slotOf(state, row, col) { return state.slots.get(key(row, col)) ?? state.defaultSlot; }

function showSlot(row, col, slot) {
  const state = currentState();
  const img = cell(row, col).querySelector("img");
  img.src = frameUrl(state, row, col, slot, false);
  img.dataset.slot = String(slot);
}

function startCycling(row, col) {
  stopCycling();
  const state = currentState();
  let slot = slotOf(state, row, col);
  page.hoverTimer = setInterval(() => {
    slot = (slot + 1) % state.frames_per_bin;
    showSlot(row, col, slot);
  }, 400);
  page.hoverCell = [row, col];
}

function stopCycling() {
  if (page.hoverTimer === null) return;
  clearInterval(page.hoverTimer);
  page.hoverTimer = null;
  const [row, col] = page.hoverCell;
  const state = currentState();
  if (cell(row, col)) showSlot(row, col, slotOf(state, row, col));
}

function binTitle(state, row, col) {
  const p = probability(state, row, col);
  return "bin " + key(row, col) + (p === null ? "" : " · P(sacrum) " + p.toFixed(2));
}

function renderGrid() {
  const state = currentState();
  const table = document.getElementById("grid");
  table.replaceChildren();
  table.style.setProperty("--rows", String(state.rows));
  table.style.setProperty("--cols", String(state.cols));
  table.style.setProperty("--aspect", String(state.frame_width / state.frame_height));
  const head = table.insertRow();
  head.append(document.createElement("th"));
  for (let col = 0; col < state.cols; col++) {
    const th = document.createElement("th");
    th.textContent = String(col);
    head.append(th);
  }
  for (let row = 0; row < state.rows; row++) {
    const tr = table.insertRow();
    const th = document.createElement("th");
    th.textContent = String(row);
    tr.append(th);
    for (let col = 0; col < state.cols; col++) {
      const td = tr.insertCell();
      td.id = "bin-" + row + "-" + col;
      td.dataset.row = String(row);
      td.dataset.col = String(col);
      td.title = binTitle(state, row, col);
      const img = document.createElement("img");
      img.alt = key(row, col);
      const heat = document.createElement("div");
      heat.className = "heat";
      const p = probability(state, row, col);
      if (p !== null) {
        heat.style.setProperty("--p", String(p));
        td.dataset.p = p.toFixed(4);
      }
      td.append(img, heat);
      td.addEventListener("click", () => { page.cursor = [row, col]; toggle(row, col); });
      td.addEventListener("mouseenter", () => startCycling(row, col));
      td.addEventListener("mouseleave", stopCycling);
      showSlot(row, col, slotOf(state, row, col));
    }
  }
  document.getElementById("title").textContent =
    state.id + " (" + state.rows + " x " + state.cols + " bins, " + state.frames_per_bin + " frames each)";
  document.getElementById("accept").hidden = state.suggestion === null;
  document.getElementById("heat-toggle").hidden = state.suggestion === null;
  renderMarks();
}

function renderDetail() {
  const state = currentState();
  const [row, col] = page.cursor;
  const slot = slotOf(state, row, col);
  document.getElementById("detail-title").textContent =
    "bin " + key(row, col) + ", frame " + (slot + 1) + " of " + state.frames_per_bin;
  const big = document.getElementById("detail-frame");
  const wanted = frameUrl(state, row, col, slot, true);
  if (big.getAttribute("src") !== wanted) big.src = wanted;
  const strip = document.getElementById("detail-strip");
  const shown = frameUrl(state, row, col, 0, false);  // rebuilt only when another bin is shown
  if (strip.dataset.shown !== shown) {
    strip.dataset.shown = shown;
    strip.style.setProperty("--k", String(state.frames_per_bin));
    strip.replaceChildren();
    for (let k = 0; k < state.frames_per_bin; k++) {
      const img = document.createElement("img");
      img.src = frameUrl(state, row, col, k, false);
      img.alt = "frame " + (k + 1);
      img.addEventListener("click", () => { state.slots.set(key(row, col), k); showSlot(row, col, k); renderDetail(); });
      strip.append(img);
    }
  }
  strip.querySelectorAll("img").forEach((img, k) => { img.className = k === slot ? "current" : ""; });
  const here = key(row, col);
  const parts = [state.sacrum.has(here) ? "sacrum" : "not sacrum"];
  const p = probability(state, row, col);
  if (p !== null) {
    parts.push("P(sacrum) " + p.toFixed(3) + " (mean over the bin's frames)");
    parts.push(state.suggested.has(here) ? "suggested sacrum" : "not suggested");
  }
  document.getElementById("detail-info").textContent = parts.join(" · ");
}

function renderMarks() {
  const state = currentState();
  for (const td of document.querySelectorAll("#grid td")) {
    const here = key(td.dataset.row, td.dataset.col);
    td.classList.toggle("sacrum", state.sacrum.has(here));
    td.classList.toggle("suggested", state.suggested.has(here));
    td.classList.toggle("cursor", here === key(page.cursor[0], page.cursor[1]));
  }
  renderDetail();
  renderSubjects();
}

function showDirty(state) {
  if (state.dirty) setStatus("unsaved", "unsaved changes in " + state.id + " (s saves)");
  else setStatus("saved", state.id + ": saved (" + state.labelState + ", version " + state.version.slice(0, 12) + ")");
}

function flip(state, here) {
  if (state.sacrum.has(here)) state.sacrum.delete(here); else state.sacrum.add(here);
}

function toggle(row, col) {
  const state = currentState();
  const here = key(row, col);
  flip(state, here);
  state.undo.push(here);
  state.dirty = true;
  renderMarks();
  showDirty(state);
}

function accept() {
  const state = currentState();
  if (state.suggestion === null) { setStatus("error", "no suggestions for " + state.id); return; }
  state.undo.push({ sacrum: new Set(state.sacrum), accepted: state.accepted });
  state.sacrum = new Set(state.suggested);
  state.accepted = true;
  state.dirty = true;
  renderMarks();
  setStatus("unsaved", "accepted " + state.suggested.size + " suggested bins of " + state.id +
    " (edit them, then s saves)");
}

function undo() {
  const state = currentState();
  const last = state.undo.pop();
  if (last === undefined) { setStatus(state.dirty ? "unsaved" : "saved", "nothing to undo"); return; }
  if (typeof last === "string") flip(state, last);
  else { state.sacrum = last.sacrum; state.accepted = last.accepted; }
  state.dirty = state.undo.length > 0;
  renderMarks();
  showDirty(state);
}

function toggleHeat() {
  const box = document.getElementById("heat");
  box.checked = !box.checked;
  document.getElementById("grid").classList.toggle("noheat", !box.checked);
}

async function openSubject(id) {
  stopCycling();
  let state = page.states.get(id);
  if (state === undefined || !state.dirty) {
    try {
      const data = await getJson("/api/subject/" + encodeURIComponent(id));
      const suggested = data.suggestion === null ? [] : data.suggestion.sacrum_bins;
      state = {
        ...data,
        sacrum: new Set(data.sacrum_bins.map(([r, c]) => key(r, c))),
        suggested: new Set(suggested.map(([r, c]) => key(r, c))),
        undo: [],
        dirty: false,
        slots: new Map(),
        defaultSlot: Math.floor(data.frames_per_bin / 2),
        labelState: data.state,
      };
      page.states.set(id, state);
    } catch (error) {
      setStatus("error", "cannot load " + id + ": " + error.message);
      return;
    }
  }
  page.current = id;
  page.cursor = [Math.min(page.cursor[0], state.rows - 1), Math.min(page.cursor[1], state.cols - 1)];
  renderGrid();
  showDirty(state);
}

function showSuggestionsInfo(model) {
  const info = document.getElementById("suggestions-info");
  info.hidden = model === null;
  if (model === null) return;
  info.textContent = "suggestions of model run " + model.run_id + ", threshold " + model.threshold +
    " (dashed: P(sacrum) >= threshold); subjects ordered by " + model.order;
}

async function refreshSubjects() {
  const data = await getJson("/api/subjects");
  page.subjects = data.subjects;
  page.suggestions = data.suggestions;
  showSuggestionsInfo(data.suggestions);
  renderSubjects();
  return data;
}

async function save() {
  const state = currentState();
  const bins = [...state.sacrum].map((text) => text.split(",").map(Number));
  const annotator = document.getElementById("annotator").value.trim() || null;
  const accepted = state.accepted && state.suggestion !== null;
  setStatus("unsaved", "saving " + state.id + "...");
  let response, body;
  try {
    response = await fetch("/api/labels", {
      method: "POST",
      headers: { "Content-Type": "application/json", "X-Token": token },
      body: JSON.stringify({ subject: state.id, base_version: state.version, sacrum_bins: bins, annotator, accepted }),
    });
    body = await response.json();
  } catch (error) {
    setStatus("error", "not saved: " + error.message);
    return;
  }
  if (!response.ok) {
    setStatus("error", (response.status === 409 ? "conflict: " : "error: ") + (body.error || response.statusText));
    return;
  }
  // This page's own write changed only this subject: edits of other subjects stay valid.
  for (const other of page.states.values()) {
    if (other.version === body.parent_version) other.version = body.version;
  }
  state.dirty = false;
  state.undo = [];
  await refreshSubjects();
  state.labelState = page.subjects.find((s) => s.id === state.id).state;
  renderGrid();
  const fromModel = body.n_by_model > 0 ? ", " + body.n_by_model + " bins as the model suggested" : "";
  setStatus("saved", state.id + ": saved, " + body.n_sacrum + " sacrum bins by " + body.annotator + fromModel +
    " (version " + body.version.slice(0, 12) + ")");
}

function step(delta) {
  const index = page.subjects.findIndex((s) => s.id === page.current);
  const next = page.subjects[index + delta];
  if (next !== undefined) openSubject(next.id);
}

function onKey(event) {
  if (event.target instanceof HTMLInputElement || page.current === null) return;
  const state = currentState();
  const [row, col] = page.cursor;
  const moves = { ArrowUp: [-1, 0], ArrowDown: [1, 0], ArrowLeft: [0, -1], ArrowRight: [0, 1] };
  if (event.key in moves) {
    const [dr, dc] = moves[event.key];
    page.cursor = [Math.max(0, Math.min(state.rows - 1, row + dr)), Math.max(0, Math.min(state.cols - 1, col + dc))];
    renderMarks();
  } else if (event.key === " ") {
    toggle(row, col);
  } else if (/^[1-9]$/.test(event.key) && Number(event.key) <= state.frames_per_bin) {
    state.slots.set(key(row, col), Number(event.key) - 1);
    showSlot(row, col, Number(event.key) - 1);
    renderDetail();
  } else if (event.key === "a") {
    accept();
  } else if (event.key === "h") {
    toggleHeat();
  } else if (event.key === "u") {
    undo();
  } else if (event.key === "s") {
    save();
  } else if (event.key === "n") {
    step(1);
  } else if (event.key === "p") {
    step(-1);
  } else {
    return;
  }
  event.preventDefault();
}

window.addEventListener("beforeunload", (event) => {
  if ([...page.states.values()].some((s) => s.dirty)) event.preventDefault();
});

async function start() {
  document.addEventListener("keydown", onKey);
  // Buttons give focus back, so that space toggles a bin rather than pressing the button again.
  const buttons = { undo, save, accept };
  for (const [id, action] of Object.entries(buttons)) {
    document.getElementById(id).addEventListener("click", (event) => { event.currentTarget.blur(); action(); });
  }
  document.getElementById("heat").addEventListener("change", (event) => {
    document.getElementById("grid").classList.toggle("noheat", !event.currentTarget.checked);
    event.currentTarget.blur();
  });
  try {
    const data = await refreshSubjects();
    if (data.subjects.length === 0) { setStatus("error", "the dataset has no subjects"); return; }
    const first = data.subjects.find((s) => s.state !== "labelled") || data.subjects[0];
    await openSubject(first.id);
  } catch (error) {
    setStatus("error", error.message);
  }
}

start();
