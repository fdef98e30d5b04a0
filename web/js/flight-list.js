// The flight list as an inspector's worklist: per flight when it was recorded, whether processing finished, its
// findings with how many are still unreviewed, need NDI follow-up or are critical, and its sign-off (or that the
// reviews changed since). The whole row is a link to the flight's page.

import { api } from "./api.js";
import { byId, chip, el, fmt } from "./dom.js";
import { showUser } from "./user.js";

export async function flightListPage() {
  await showUser();
  const flights = await api("/api/flights");
  document.querySelector("#flights tbody").replaceChildren(...flights.map(flightRow));
  byId("flights-empty").hidden = flights.length > 0;
  const open = flights.filter((f) => f.review.unreviewed > 0).length;
  byId("flights-summary").textContent =
    `${flights.length} flight${flights.length === 1 ? "" : "s"}, ${open} with findings to review`;
}

// A count that needs someone's attention is marked; "–" while the flight has no findings to count yet.
function count(value, ready) {
  if (!ready) return el("td", { class: "num muted" }, "–");
  return el("td", { class: `num${value > 0 ? " attention" : ""}` }, String(value));
}

function recorded(f) {
  const date = fmt.date(f.recorded_at);
  if (f.recorded_from === "recording") return el("td", {}, date);
  return el("td", { title: "The recording's clock is not a calendar time: this is when it was ingested" },
    `${date} `, el("span", { class: "muted" }, "(ingested)"));
}

function signoff(f) {
  const { state, signed_by: by, at } = f.signoff;
  const text = state === "not signed off" ? state : `${state} (${by}, ${fmt.date(at)})`;
  return el("td", { class: `signoff signoff-${state.replaceAll(" ", "-")}` }, text);
}

function flightRow(f) {
  const outOfDomain = f.domain_check && f.domain_check.in_domain === false;
  const warning = () => el("span", { class: "chip status-out-of-domain", title: f.domain_check.rule }, "out of domain");
  const name = el("td", {}, el("a", { href: `/flights/${f.id}` }, f.name), ...(outOfDomain ? [" ", warning()] : []));
  const row = el(
    "tr",
    { dataset: { flightId: f.id } },
    name,
    el("td", {}, `${f.structure.kind} · ${f.structure.identifier}`),
    recorded(f),
    el("td", {}, chip(f.status)),
    el("td", { class: "num" }, f.ready ? String(f.review.findings) : "–"),
    count(f.review.unreviewed, f.ready),
    count(f.review.follow_up, f.ready),
    count(f.review.critical, f.ready),
    signoff(f),
  );
  row.addEventListener("click", (event) => {
    if (event.target.tagName !== "A") window.location.href = `/flights/${f.id}`;
  });
  return row;
}
