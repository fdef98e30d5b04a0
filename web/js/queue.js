// The findings queue: the flight's findings, most confident first by default (the calibrated confidence), sorted
// and filtered by confidence, class, status and length, the selected one highlighted; j/k (or ↓/↑) move through it.
// "show weak evidence" also lists the findings below the run's reporting threshold, labelled weak (a reviewed weak
// finding is listed, with its review, either way). The list comes a page at a time: the first page at once, the
// next as the inspector scrolls near the end of the table, clicks "more" or steps past its last row with j/↓.
//
// Emits (on document):
//   finding-selected {findingId, jump}   the inspector chose a finding (a row, j/k); `jump`: show its best
//                                        frame. The frame chips, the 3D scene and an undo (review.js) emit it too.
//   queue-filtered   {filter}            the list is loaded again under `filter` ({statuses, kinds,
//                                        min_confidence, min_length_mm, max_length_mm}; null: any), which the
//                                        3D view applies to its markers.
// Listens: finding-selected (highlight its row), finding-changed (redraw its row).

import { request } from "./api.js";
import { byId, chip, el, fmt } from "./dom.js";
import { emit, on } from "./events.js";
import { onKey } from "./keyboard.js";

const PAGE = 100; // findings a request asks for: an ordinary flight whole, a long one's most confident first
const FILTERS = [
  "queue-confidence",
  "queue-kind",
  "queue-status",
  "queue-min-length",
  "queue-max-length",
  "queue-weak",
];

export async function showQueue(flight, vocabulary) {
  // shown: findings in the table; total: in the whole list; asked: counts the list's reloads, so that a page
  // answered after the filters changed is dropped; more: the page on its way, if one is.
  const queue = { flight, vocabulary, selected: null, kinds: new Set(), shown: 0, total: 0, asked: 0, more: null };
  const load = () => {
    emit("queue-filtered", { filter: queueFilter() });
    return loadFindings(queue);
  };
  const more = moreControl(queue);
  byId("findings").after(more);
  new IntersectionObserver((entries) => entries.some((e) => e.isIntersecting) && loadMore(queue), {
    root: more.closest(".table-scroll"),
    rootMargin: "200px",
  }).observe(more);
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

// The filters as the 3D view's markers take them (the body of PUT /api/flights/{id}/scene/filter).
function queueFilter() {
  const value = (id) => byId(id).value;
  const number = (id) => (value(id) === "" ? null : Number(value(id)));
  return {
    statuses: value("queue-status") ? [value("queue-status")] : null,
    kinds: value("queue-kind") ? [value("queue-kind")] : null,
    min_confidence: Number(value("queue-confidence")),
    min_length_mm: number("queue-min-length"),
    max_length_mm: number("queue-max-length"),
    include_weak: byId("queue-weak").checked,
  };
}

// One page of the list as the filters now say, from place `offset`: {findings, total}.
async function findingsPage(queue, offset) {
  const query = queueQuery();
  query.set("limit", String(PAGE));
  query.set("offset", String(offset));
  const response = await request(`/api/flights/${queue.flight.id}/findings?${query}`);
  const findings = await response.json();
  return { findings, total: Number(response.headers.get("X-Total-Count") ?? findings.length) };
}

async function loadFindings(queue) {
  const asked = ++queue.asked;
  queue.more = null;
  const { findings, total } = await findingsPage(queue, 0);
  if (asked !== queue.asked) return; // the filters changed while it was on its way
  document.querySelector("#findings tbody").replaceChildren();
  queue.shown = 0;
  showPage(queue, findings, total);
  byId("findings-empty").hidden = total > 0;
}

// The next page, appended; one at a time, and none once the table holds the whole list.
function loadMore(queue) {
  if (queue.more || queue.shown >= queue.total) return queue.more;
  const asked = queue.asked;
  queue.more = findingsPage(queue, queue.shown).then(({ findings, total }) => {
    if (asked !== queue.asked) return;
    queue.more = null;
    showPage(queue, findings, total);
  });
  return queue.more;
}

function showPage(queue, findings, total) {
  const kindSelect = byId("queue-kind");
  for (const f of findings) {
    if (!queue.kinds.has(f.kind)) {
      queue.kinds.add(f.kind);
      kindSelect.append(el("option", { value: f.kind }, f.kind));
    }
  }
  document.querySelector("#findings tbody").append(...findings.map((f) => findingRow(queue, f)));
  queue.shown += findings.length;
  queue.total = total;
  byId("findings-count").textContent = String(total);
  const more = byId("findings-more");
  more.hidden = queue.shown >= total;
  more.querySelector("span").textContent = `${queue.shown} of ${total} shown`;
}

// Below the table: how much of the list it shows, and a button for the next page.
function moreControl(queue) {
  const button = el("button", { type: "button" }, `${PAGE} more`);
  button.addEventListener("click", () => loadMore(queue));
  return el("p", { id: "findings-more", class: "muted", hidden: true }, el("span", {}), " ", button);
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

// One row down or up; past the last row shown, the next page first (when the list has more).
async function moveSelection(queue, step) {
  let rows = [...document.querySelectorAll("#findings tbody tr")];
  const at = rows.findIndex((r) => Number(r.dataset.findingId) === queue.selected);
  if (at + step >= rows.length && queue.shown < queue.total) {
    await loadMore(queue);
    rows = [...document.querySelectorAll("#findings tbody tr")];
  }
  if (!rows.length) return;
  const next = at < 0 ? 0 : Math.min(Math.max(at + step, 0), rows.length - 1);
  emit("finding-selected", { findingId: Number(rows[next].dataset.findingId), jump: true });
}
