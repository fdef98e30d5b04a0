// Across inspections: each finding matched to the latest earlier flight of the same structure, with its growth.

import { api } from "./api.js";
import { byId, el, fmt } from "./dom.js";

const growth = (mm) => (mm === null ? "–" : (mm >= 0 ? "+" : "") + mm.toFixed(1));

export async function showComparison(flight) {
  const comparison = await api(`/api/flights/${flight.id}/comparison`);
  if (!comparison.earlier_flights.length) return;
  byId("comparison-panel").hidden = false;
  const earlier = comparison.earlier_flights.map((f) => f.name).join(", ");
  byId("comparison-summary").textContent =
    `Compared with ${earlier}: ${comparison.new_count} new, ${comparison.matched_count} seen before.`;
  const rows = comparison.matches.map((m) =>
    el(
      "tr",
      { dataset: { findingId: m.finding_id }, class: m.new ? "new-finding" : "" },
      el("td", {}, `F${m.finding_id}${m.new ? " (new)" : ""}`),
      el("td", {}, m.earlier_flight || "–"),
      el("td", { class: "num" }, fmt.mm(m.earlier_length_mm)),
      el("td", { class: "num" }, fmt.mm(m.length_mm)),
      el("td", { class: "num" }, growth(m.growth_mm)),
    ),
  );
  document.querySelector("#comparison tbody").replaceChildren(...rows);
}
