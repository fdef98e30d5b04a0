// Across inspections: this flight against an earlier flight of the same structure (the latest, or the one picked).
// A row per earlier finding, with its id, disposition, severity and notes, found again or "not found again", then
// the findings new since; growth with its 1-sigma band, flagged significant beyond two sigma. A row opens its
// finding: this flight's in the detail panel, or the earlier one's in its own flight's page.
//
// Emits (on document): finding-selected {findingId, jump: true} when a row with a finding of this flight is clicked.
// Listens: finding-selected (highlight the row of that finding), run-promoted (compare the new list).

import { api } from "./api.js";
import { byId, el, fmt } from "./dom.js";
import { emit, on } from "./events.js";

const COLUMNS = ["Earlier", "Disposition", "Notes", "Then mm", "Now", "Now mm", "Growth mm"];
const NUMERIC = new Set(["Then mm", "Now mm", "Growth mm"]);

const signed = (mm) => (mm >= 0 ? "+" : "−") + Math.abs(mm).toFixed(1);
const withSigma = (value, sigma, show = fmt.mm) =>
  value === null ? "–" : sigma === null ? show(value) : `${show(value)} ± ${sigma.toFixed(1)}`;
const length = (finding) => (finding ? withSigma(finding.length_mm, finding.length_sigma_mm) : "–");
const earlierHref = (finding) => `/flights/${finding.flight_id}?finding=${finding.id}`;

export async function showComparison(flight, vocabulary) {
  let selected = null;
  let earlierId = null; // the latest earlier flight until one is picked
  on("finding-selected", ({ findingId }) => {
    selected = findingId;
    highlight(selected);
  });
  const load = async (picked) => {
    earlierId = picked;
    const query = earlierId ? `?earlier=${earlierId}` : "";
    const comparison = await api(`/api/flights/${flight.id}/comparison${query}`);
    if (!comparison.earlier_flight) return;
    byId("comparison-panel").hidden = false;
    showEarlierChoice(comparison, load);
    byId("comparison-summary").textContent = summary(comparison);
    const table = byId("comparison");
    table.classList.add("selectable");
    table.querySelector("thead").replaceChildren(
      el("tr", {}, ...COLUMNS.map((c) => el("th", NUMERIC.has(c) ? { class: "num" } : {}, c))),
    );
    table.querySelector("tbody").replaceChildren(...comparison.rows.map((r) => comparisonRow(r, vocabulary)));
    highlight(selected);
  };
  on("run-promoted", () => load(earlierId));
  await load(null);
}

function highlight(findingId) {
  for (const row of document.querySelectorAll("#comparison tbody tr")) {
    row.classList.toggle("selected", Number(row.dataset.findingId) === findingId);
  }
}

function summary(comparison) {
  const { earlier_flight: earlier, significant_growth_count: grew } = comparison;
  const found = `${comparison.found_again_count} found again${grew ? ` (${grew} grew significantly)` : ""}`;
  return (
    `Compared with ${earlier.name} (${fmt.date(earlier.created_at)}), matched within ` +
    `${comparison.gate_mm.toFixed(0)} mm: ${found}, ${comparison.not_found_again_count} not found again, ` +
    `${comparison.new_count} new since.`
  );
}

// A choice of earlier flight, shown when the structure has more than one.
function showEarlierChoice(comparison, load) {
  let choice = byId("comparison-earlier");
  if (comparison.earlier_flights.length < 2) return;
  if (!choice) {
    choice = el("select", { id: "comparison-earlier" });
    choice.addEventListener("change", () => load(Number(choice.value)));
    byId("comparison-summary").before(el("label", {}, "Compare with ", choice));
  }
  choice.replaceChildren(
    ...comparison.earlier_flights.map((f) =>
      el("option", { value: String(f.id) }, `${f.name} (${fmt.date(f.created_at)})`),
    ),
  );
  choice.value = String(comparison.earlier_flight.id);
}

function comparisonRow(row, vocabulary) {
  const { earlier, later } = row;
  const tr = el(
    "tr",
    { class: row.change.replaceAll(" ", "-"), dataset: { change: row.change, ...(later ? { findingId: later.id } : {}) } },
    el("td", {}, earlier ? earlierLink(earlier) : "new since"),
    el("td", { class: "wrap" }, earlier ? review(earlier, vocabulary) : "–"),
    el("td", { class: "wrap" }, earlier?.notes || "–"),
    el("td", { class: "num" }, length(earlier)),
    el("td", {}, later ? `F${later.id}` : "not found again"),
    el("td", { class: "num" }, length(later)),
    el("td", { class: "num" }, growth(row)),
  );
  tr.addEventListener("click", () => {
    if (later) emit("finding-selected", { findingId: later.id, jump: true });
    else window.location.assign(earlierHref(earlier));
  });
  return tr;
}

function earlierLink(finding) {
  const link = el("a", { href: earlierHref(finding), title: "Open it in its flight" }, `F${finding.id}`);
  link.addEventListener("click", (event) => event.stopPropagation());
  return finding.weak_evidence ? el("span", {}, link, " (weak)") : link;
}

function review(finding, vocabulary) {
  const disposition = finding.disposition ? vocabulary.label(finding.disposition) : "not reviewed";
  return finding.severity ? `${disposition} · ${finding.severity}` : disposition;
}

function growth(row) {
  if (row.growth_mm === null) return "–";
  const text = withSigma(row.growth_mm, row.growth_sigma_mm, signed);
  return row.significant_growth ? el("span", {}, text, " ", el("strong", { class: "growth-flag" }, "significant")) : text;
}
