// The selected finding's review history, newest first, near the top of its detail: when (to the second), who,
// which field, from what to what, in the words the page uses elsewhere (a disposition's label, not its name).
//
// Listens: finding-selected, finding-changed.

import { api } from "./api.js";
import { byId, el, fmt } from "./dom.js";
import { on } from "./events.js";

const FIELD_LABELS = {
  disposition: "Disposition",
  severity: "Severity",
  notes: "Notes",
  carried_over: "Carried over",
  not_found_again: "Not found again",
};

// `vocabulary`: the review vocabulary (vocabulary.js), for the dispositions' labels.
export function showHistory(vocabulary) {
  let selected = null;
  const value = (field, v) => {
    if (v === null || v === undefined) return "–";
    return field === "disposition" ? vocabulary.label(v) : v;
  };
  const load = async (id) => {
    const events = await api(`/api/findings/${id}/history`);
    if (selected !== id) return;
    const rows = events
      .slice()
      .reverse()
      .map((e) =>
        el(
          "tr",
          { dataset: { field: e.field } },
          el("td", { class: "when" }, fmt.dateSeconds(e.at)),
          el("td", {}, e.actor),
          el("td", {}, FIELD_LABELS[e.field] ?? e.field.replace(/_/g, " ")),
          el("td", {}, value(e.field, e.before)),
          el("td", {}, value(e.field, e.after)),
        ),
      );
    document.querySelector("#history tbody").replaceChildren(...rows);
    byId("history-empty").hidden = rows.length > 0;
    byId("history").closest(".table-scroll").hidden = rows.length === 0;
  };
  on("finding-selected", ({ findingId }) => {
    selected = findingId;
    load(findingId);
  });
  on("finding-changed", ({ finding }) => {
    if (finding.id === selected) load(finding.id);
  });
}
