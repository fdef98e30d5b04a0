// The findings queue: the flight's findings, most confident first by default (the calibrated confidence), sorted
// and filtered by confidence, class, status and length, the selected one highlighted; j/k (or ↓/↑) move through it.
// "show weak evidence" also lists the findings below the run's reporting threshold, labelled weak (a reviewed weak
// finding is listed, with its review, either way).
//
// Emits (on document):
//   finding-selected {findingId, jump}   the inspector chose a finding (a row, j/k); `jump`: show its best
//                                        frame. The frame chips, the 3D scene and an undo (review.js) emit it too.
// Listens: finding-selected (highlight its row), finding-changed (redraw its row).

import { api } from "./api.js";
import { byId, chip, el, fmt } from "./dom.js";
import { emit, on } from "./events.js";
import { onKey } from "./keyboard.js";

const FILTERS = [
  "queue-confidence",
  "queue-kind",
  "queue-status",
  "queue-min-length",
  "queue-max-length",
  "queue-weak",
];

export async function showQueue(flight, vocabulary) {
  const queue = { flight, vocabulary, selected: null, kinds: new Set() };
  const load = () => loadFindings(queue);
  byId("findings-sort").addEventListener("change", load);
  byId("queue-status").append(...vocabulary.statuses.map((s) => el("option", { value: s }, s)));
  const confidence = byId("queue-confidence");
  confidence.addEventListener("input", () => {
    byId("queue-confidence-value").textContent = fmt.percent(Number(confidence.value));
  });
  for (const id of FILTERS) byId(id).addEventListener("change", load);
  onKey(["j", "ArrowDown"], (event) => {
    event.preventDefault();
    moveSelection(queue, 1);
  });
  onKey(["k", "ArrowUp"], (event) => {
    event.preventDefault();
    moveSelection(queue, -1);
  });
  on("finding-selected", ({ findingId }) => highlight(queue, findingId));
  on("finding-changed", ({ finding }) => {
    const row = document.querySelector(`#findings tbody tr[data-finding-id='${finding.id}']`);
    if (row) row.replaceWith(findingRow(queue, finding));
  });
  on("run-promoted", load); // the list is now the promoted run's
  await load();
}

function queueQuery() {
  const value = (id) => byId(id).value;
  const query = new URLSearchParams({ sort: value("findings-sort") });
  if (Number(value("queue-confidence")) > 0) query.set("min_confidence", value("queue-confidence"));
  if (value("queue-kind")) query.append("kind", value("queue-kind"));
  if (value("queue-status")) query.append("status", value("queue-status"));
  if (value("queue-min-length") !== "") query.set("min_length_mm", value("queue-min-length"));
  if (value("queue-max-length") !== "") query.set("max_length_mm", value("queue-max-length"));
  if (byId("queue-weak").checked) query.set("all", "true");
  return query;
}

async function loadFindings(queue) {
  const findings = await api(`/api/flights/${queue.flight.id}/findings?${queueQuery()}`);
  const kindSelect = byId("queue-kind");
  for (const f of findings) {
    if (!queue.kinds.has(f.kind)) {
      queue.kinds.add(f.kind);
      kindSelect.append(el("option", { value: f.kind }, f.kind));
    }
  }
  document.querySelector("#findings tbody").replaceChildren(...findings.map((f) => findingRow(queue, f)));
  byId("findings-count").textContent = String(findings.length);
  byId("findings-empty").hidden = findings.length > 0;
}

function findingRow(queue, f) {
  const disposition = f.disposition ? queue.vocabulary.label(f.disposition) : "–";
  const row = el(
    "tr",
    { dataset: { findingId: f.id, status: f.status }, class: f.weak_evidence ? "weak" : "", tabindex: "0" },
    idCell(f),
    el("td", {}, f.kind),
    el("td", { class: "num" }, confidenceBar(f)),
    el("td", { class: "num" }, String(f.observations)),
    el("td", { class: "num" }, fmt.mm(f.length_mm)),
    el("td", {}, chip(f.status)),
    el("td", { class: "disposition" }, disposition),
    el("td", { class: "severity" }, f.severity || "–"),
  );
  row.addEventListener("click", () => emit("finding-selected", { findingId: f.id, jump: true }));
  row.title = "Triage it: its views, crops and review";
  if (f.id === queue.selected) row.classList.add("selected");
  return row;
}

// Its id, labelled when it is weak evidence (below the run's reporting threshold) or its run did not find it again.
function idCell(f) {
  const weak = f.weak_evidence ? el("span", { class: "weak-label" }, "weak evidence") : null;
  const lost = f.not_found_again_in
    ? el("span", { class: "not-found-label" }, `not found again in run ${f.not_found_again_in}`)
    : null;
  return el("td", {}, `F${f.id}`, weak, lost);
}

// The calibrated confidence; its detector's own score on hover.
function confidenceBar(f) {
  const detector = f.detector_confidence === null ? "" : `; its detector's score ${fmt.percent(f.detector_confidence)}`;
  return el(
    "span",
    { class: "confidence", title: `calibrated: ${fmt.percent(f.confidence)} likely real${detector}` },
    el("span", { class: "bar", style: { "--value": `${Math.round(f.confidence * 100)}%` } }),
    fmt.percent(f.confidence),
  );
}

function highlight(queue, findingId) {
  queue.selected = findingId;
  for (const row of document.querySelectorAll("#findings tbody tr")) {
    const chosen = Number(row.dataset.findingId) === findingId;
    row.classList.toggle("selected", chosen);
    if (chosen) row.scrollIntoView({ block: "nearest" });
  }
}

function moveSelection(queue, step) {
  const rows = [...document.querySelectorAll("#findings tbody tr")];
  if (!rows.length) return;
  const at = rows.findIndex((r) => Number(r.dataset.findingId) === queue.selected);
  const next = at < 0 ? 0 : Math.min(Math.max(at + step, 0), rows.length - 1);
  emit("finding-selected", { findingId: Number(rows[next].dataset.findingId), jump: true });
}
