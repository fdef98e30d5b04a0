// The report's set-up on the flight page, in a panel that opens on demand: the header the report prints (aircraft,
// zone, task card and AMM/SRM references, method, equipment, lighting, inspector, NRC or work orders; the fields and
// their labels come from the server's model), the structure frame (structure-frame.js), and the completeness check:
// what the report still lacks before a lead signs it off. Inspectors edit the header; viewers read it.
//
// Listens: finding-changed, run-promoted, report-setup-changed (ask for the completeness again).
// Emits (on document): report-setup-changed after the header is saved.

import { api } from "./api.js";
import { el } from "./dom.js";
import { emit, on } from "./events.js";
import { showStructureFrame } from "./structure-frame.js";
import { atLeast } from "./user.js";

export async function showReportSetup(flight, me) {
  const completeness = el("ul", { id: "report-missing", class: "report-missing" });
  const summary = el("span", { class: "muted", id: "report-completeness", role: "status" });
  const header = el("section", { class: "report-header" }, el("h3", {}, "Header"));
  const frame = el("section", { class: "report-frame" }, el("h3", {}, "Structure frame"));
  const panel = el(
    "details",
    { class: "panel report-setup", id: "report-setup" },
    el("summary", { class: "panel-head" }, el("h2", {}, "Report"), summary),
    el("section", {}, el("h3", {}, "Completeness"), completeness),
    header,
    frame,
  );
  document.getElementById("inspection").append(panel);
  const refresh = () => showCompleteness(flight, summary, completeness).catch((error) => (summary.textContent = error.message));
  on("finding-changed", refresh);
  on("run-promoted", refresh);
  on("report-setup-changed", refresh);
  await Promise.all([refresh(), showHeaderForm(flight, me, header), showStructureFrame(flight, me, frame)]);
}

async function showCompleteness(flight, summary, list) {
  const state = await api(`/api/flights/${flight.id}/report/completeness`);
  summary.textContent = state.complete ? "complete, signed off" : `${state.missing.length} things missing · draft`;
  list.replaceChildren(
    ...(state.complete ? [el("li", {}, "Nothing missing: the report is complete and signed off.")] : []),
    ...state.missing.map((line) => el("li", { class: "missing" }, line)),
  );
}

async function showHeaderForm(flight, me, container) {
  const editable = atLeast(me, "inspector");
  const { fields, values } = await api(`/api/flights/${flight.id}/report-metadata/form`);
  const grid = { display: "grid", "grid-template-columns": "repeat(auto-fill, minmax(240px, 1fr))", "column-gap": "16px" };
  const form = el("form", { id: "report-metadata-form", class: "report-metadata", style: grid });
  const inputs = {};
  for (const field of fields) {
    let input;
    if (field.choices) {
      input = el("select", { name: field.name }, el("option", { value: "" }, "not entered"));
      input.append(...Object.entries(field.choices).map(([value, label]) => el("option", { value }, label)));
    } else {
      input = el("input", { name: field.name, placeholder: field.description });
      if (field.max_length) input.maxLength = field.max_length;
    }
    input.value = values[field.name] ?? "";
    input.disabled = !editable;
    inputs[field.name] = input;
    form.append(el("label", { class: "dialog-field", title: field.description }, field.label, input));
  }
  const message = el("p", { class: "notice", id: "report-metadata-message", role: "status", hidden: "" });
  container.append(form, message);
  if (!editable) return;
  const save = el("button", { type: "submit", class: "button", id: "report-metadata-save" }, "Save header");
  form.append(save);
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const body = Object.fromEntries(Object.entries(inputs).map(([name, input]) => [name, input.value.trim() || null]));
    try {
      await api(`/api/flights/${flight.id}/report-metadata`, { method: "PUT", body });
      message.textContent = "Header saved; the report carries it.";
      message.classList.remove("error");
      emit("report-setup-changed", {});
    } catch (error) {
      message.textContent = error.message;
      message.classList.add("error");
    }
    message.hidden = false;
  });
}
