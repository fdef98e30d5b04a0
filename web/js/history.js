// The selected finding's review history, newest first: who changed which field when, from what to what.

import { api } from "./api.js";
import { el, fmt } from "./dom.js";
import { on } from "./events.js";

export function showHistory() {
  let selected = null;
  const load = async (id) => {
    const events = await api(`/api/findings/${id}/history`);
    if (selected !== id) return;
    const rows = events
      .slice()
      .reverse()
      .map((e) =>
        el("tr", {}, el("td", {}, fmt.date(e.at)), el("td", {}, e.actor), el("td", {}, e.field),
          el("td", {}, e.before ?? "–"), el("td", {}, e.after ?? "–")),
      );
    document.querySelector("#history tbody").replaceChildren(...rows);
  };
  on("finding-selected", ({ findingId }) => {
    selected = findingId;
    load(findingId);
  });
  on("finding-changed", ({ finding }) => {
    if (finding.id === selected) load(finding.id);
  });
}
