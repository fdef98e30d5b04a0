// The structure frame the report gives positions in: an origin and three named axes in the flight's world
// (station, stringer and buttline or waterline on an aircraft). Everyone sees it; a lead edits it here, starts from a
// preset, or loads a frame file (JSON, as GET /api/flights/{id}/structure-frame gives it) and saves it. The server
// validates it (square axes, a pitch for a counted axis) and says what is wrong.
//
// Emits (on document): report-setup-changed after a save or removal (the completeness check asks again).

import { api } from "./api.js";
import { el } from "./dom.js";
import { emit } from "./events.js";
import { atLeast } from "./user.js";

const axis = (name, label, direction, unit, extra = {}) => ({ name, label, direction, unit, at_origin: 0, ...extra });
// Starting points, each edited to the structure's own datum before it is saved.
const PRESETS = {
  "Aircraft, fuselage side": {
    kind: "aircraft",
    origin: [0, 0, 0],
    axes: [
      axis("station", "STA", [1, 0, 0], "in"),
      axis("stringer", "S", [0, 0, -1], "count", { pitch_mm: 200 }),
      axis("buttline", "BL", [0, 1, 0], "in"),
    ],
  },
  "Aircraft, crown or belly": {
    kind: "aircraft",
    origin: [0, 0, 0],
    axes: [
      axis("station", "STA", [1, 0, 0], "in"),
      axis("stringer", "S", [0, 1, 0], "count", { pitch_mm: 200 }),
      axis("waterline", "WL", [0, 0, 1], "in"),
    ],
  },
  "Bridge or other structure (x, y, z)": {
    kind: "generic",
    origin: [0, 0, 0],
    axes: [axis("x", "X", [1, 0, 0], "m"), axis("y", "Y", [0, 1, 0], "m"), axis("z", "Z", [0, 0, 1], "m")],
  },
};

const numberInput = (value, label) =>
  el("input", { type: "number", step: "any", value: String(value ?? ""), "aria-label": label, style: { width: "5.5em" } });

export async function showStructureFrame(flight, me, container) {
  const lead = atLeast(me, "lead");
  const state = await api(`/api/flights/${flight.id}/structure-frame`);
  const message = el("p", { class: "notice", id: "structure-frame-message", role: "status", hidden: "" });
  const form = el("form", { id: "structure-frame-form", class: "structure-frame" });
  const status = el("p", { class: "muted", id: "structure-frame-status" });
  const say = (text, isError = false) => {
    message.textContent = text;
    message.classList.toggle("error", isError);
    message.hidden = !text;
  };
  const draw = (frame) => drawForm(form, frame, state.units, !lead);
  status.textContent = state.defined
    ? "Positions in the report are given in this frame."
    : "No structure frame yet: the report gives positions in the flight's world frame (metres).";
  draw(state.frame ?? PRESETS[Object.keys(PRESETS)[0]]);
  container.append(status, form, message);
  if (!lead) return;

  const preset = el(
    "select",
    { id: "structure-frame-preset", "aria-label": "Start from a preset" },
    el("option", { value: "" }, "Start from a preset…"),
    ...Object.keys(PRESETS).map((name) => el("option", { value: name }, name)),
  );
  preset.addEventListener("change", () => preset.value && draw(PRESETS[preset.value]));
  const file = el("input", { type: "file", accept: ".json,application/json", id: "structure-frame-file" });
  file.addEventListener("change", async () => {
    try {
      const loaded = JSON.parse(await file.files[0].text());
      draw(loaded.frame ?? loaded); // a saved GET answer or the bare frame
      say(`Loaded ${file.files[0].name}; save to use it.`);
    } catch (error) {
      say(`${file.files[0].name} is not a frame file: ${error.message}`, true);
    }
  });
  const save = el("button", { type: "submit", class: "button", id: "structure-frame-save" }, "Save frame");
  const remove = el("button", { type: "button", class: "button", id: "structure-frame-remove" }, "Remove");
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    try {
      await api(`/api/flights/${flight.id}/structure-frame`, { method: "PUT", body: readForm(form) });
      status.textContent = "Positions in the report are given in this frame.";
      say("Structure frame saved.");
      emit("report-setup-changed", {});
    } catch (error) {
      say(error.message, true);
    }
  });
  remove.addEventListener("click", async () => {
    await api(`/api/flights/${flight.id}/structure-frame`, { method: "DELETE" });
    status.textContent = "No structure frame: the report gives positions in the flight's world frame (metres).";
    say("Structure frame removed.");
    emit("report-setup-changed", {});
  });
  container.append(
    el("div", { class: "filter-actions" }, preset, el("label", {}, "Load a frame file ", file), save, remove),
  );
  save.setAttribute("form", form.id);
}

function drawForm(form, frame, units, readOnly) {
  const kind = el(
    "select",
    { name: "kind", "aria-label": "Kind" },
    ...["aircraft", "generic"].map((k) => el("option", { value: k }, k)),
  );
  kind.value = frame.kind ?? "generic";
  const description = el("input", {
    name: "description",
    value: frame.description ?? "",
    maxlength: "200",
    "aria-label": "Description",
    placeholder: "where the datum comes from (SRM figure, survey)",
  });
  const origin = (frame.origin ?? [0, 0, 0]).map((v, i) => numberInput(v, `Origin ${"xyz"[i]} (m)`));
  origin.forEach((input, i) => (input.dataset.origin = String(i)));
  const rows = frame.axes.map((a, index) => axisRow(a, index, units));
  form.replaceChildren(
    el("label", {}, "Kind ", kind),
    el("label", {}, " Description ", description),
    el("p", {}, "Origin in the flight's world (m): ", ...origin),
    el(
      "div",
      { class: "table-scroll" },
      el(
      "table",
      { class: "grid compact", id: "structure-frame-axes" },
      el(
        "thead",
        {},
        el(
          "tr",
          {},
          ...["Name", "Label", "Direction x, y, z (world)", "Unit", "Pitch mm", "Value at origin"].map((h) =>
            el("th", {}, h),
          ),
        ),
      ),
      el("tbody", {}, ...rows),
    ),
    ),
  );
  for (const control of form.querySelectorAll("input, select")) control.disabled = readOnly;
}

function axisRow(a, index, units) {
  const unit = el("select", { "data-field": "unit", "aria-label": `Axis ${index + 1} unit` });
  unit.append(...units.map((u) => el("option", { value: u }, u)));
  unit.value = a.unit;
  const text = (field, value, label, size) =>
    el("input", { "data-field": field, value: value ?? "", "aria-label": label, size: String(size) });
  const direction = a.direction.map((v, i) => {
    const input = numberInput(v, `Axis ${index + 1} direction ${"xyz"[i]}`);
    input.dataset.direction = String(i);
    return input;
  });
  const pitch = numberInput(a.pitch_mm, `Axis ${index + 1} pitch (mm)`);
  pitch.dataset.field = "pitch_mm";
  const atOrigin = numberInput(a.at_origin, `Axis ${index + 1} value at the origin`);
  atOrigin.dataset.field = "at_origin";
  return el(
    "tr",
    { "data-axis": String(index) },
    el("td", {}, text("name", a.name, `Axis ${index + 1} name`, 10)),
    el("td", {}, text("label", a.label, `Axis ${index + 1} label`, 4)),
    el("td", {}, ...direction),
    el("td", {}, unit),
    el("td", {}, pitch),
    el("td", {}, atOrigin),
  );
}

// The form as the API's StructureFrame; the server checks the rest.
function readForm(form) {
  const number = (input) => (input.value === "" ? null : Number(input.value));
  const origin = [...form.querySelectorAll("[data-origin]")].map(number);
  const axes = [...form.querySelectorAll("tr[data-axis]")].map((row) => {
    const field = (name) => row.querySelector(`[data-field="${name}"]`);
    const unit = field("unit").value;
    return {
      name: field("name").value.trim(),
      label: field("label").value.trim(),
      direction: [...row.querySelectorAll("[data-direction]")].map(number),
      unit,
      pitch_mm: unit === "count" ? number(field("pitch_mm")) : null,
      at_origin: number(field("at_origin")) ?? 0,
    };
  });
  return {
    kind: form.querySelector("[name=kind]").value,
    description: form.querySelector("[name=description]").value.trim(),
    origin,
    axes,
  };
}
