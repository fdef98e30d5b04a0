// The enhancement chain: one card per filter in order (move, remove), one control per parameter generated from
// the filter's JSON schema (a slider with the schema's range, step and unit; a selector for a choice), the menu
// that adds a filter, and the detector run on the enhanced image.
//
// Emits (on document):
//   enhancement-changed {chain, detector}   the chain ([{name, params}], in order) or the detector (a name, or
//                                           null for none) changed; also once when the panel starts.

import { byId, el } from "./dom.js";
import { emit } from "./events.js";

export const filterLabel = (name) => name.replace(/_/g, " ");

const defaults = (entry) =>
  Object.fromEntries(Object.entries(entry.params.properties).map(([key, field]) => [key, field.default]));

// `catalogue`: filter name -> its /api/pipelines entry; `chain`: the steps to start from.
export function setupChain({ catalogue, detectors, chain }) {
  const steps = chain.map((step) => ({ name: step.name, params: { ...step.params } }));
  const changed = () =>
    emit("enhancement-changed", {
      chain: steps.map((step) => ({ name: step.name, params: { ...step.params } })),
      detector: byId("filter-detector").value || null,
    });
  const render = () => {
    const cards = steps.map((_, position) => stepCard(steps, position, catalogue, { rerender, changed }));
    byId("filter-chain").replaceChildren(...cards);
    byId("filter-chain-empty").hidden = steps.length > 0;
  };
  const rerender = () => {
    render();
    changed();
  };

  const add = byId("filter-add");
  add.replaceChildren(
    el("option", { value: "" }, "Add a filter…"),
    ...[...catalogue.values()].map((entry) =>
      el("option", { value: entry.name, title: entry.summary },
        `${filterLabel(entry.name)}${entry.inputs.includes("right") ? " (stereo)" : ""}`),
    ),
  );
  add.addEventListener("change", () => {
    if (!add.value) return;
    steps.push({ name: add.value, params: defaults(catalogue.get(add.value)) });
    add.value = "";
    rerender();
  });
  const detector = byId("filter-detector");
  detector.replaceChildren(
    el("option", { value: "" }, "no detector"),
    ...detectors.map((name) => el("option", { value: name }, name)),
  );
  detector.addEventListener("change", changed);
  rerender();
}

function stepCard(steps, position, catalogue, { rerender, changed }) {
  const step = steps[position];
  const entry = catalogue.get(step.name);
  const move = (delta) => {
    const target = position + delta;
    if (target < 0 || target >= steps.length) return;
    [steps[position], steps[target]] = [steps[target], steps[position]];
    rerender();
  };
  const remove = () => {
    steps.splice(position, 1);
    rerender();
  };
  const head = el(
    "div",
    { class: "step-head" },
    el("strong", {}, `${position + 1}. ${filterLabel(step.name)}`),
    entry.inputs.includes("right") ? el("span", { class: "tag" }, "stereo") : null,
    el("span", { class: "step-buttons" },
      smallButton("↑", "Earlier in the chain", () => move(-1)),
      smallButton("↓", "Later in the chain", () => move(1)),
      smallButton("✕", "Remove", remove)),
  );
  const fields = Object.entries(entry.params.properties).map(([key, field]) => control(step, key, field, changed));
  return el("li", { class: "step", dataset: { filter: step.name } }, head,
    el("p", { class: "muted step-summary" }, entry.summary), ...fields);
}

function smallButton(text, title, onClick) {
  const node = el("button", { type: "button", class: "small", title, "aria-label": title }, text);
  node.addEventListener("click", onClick);
  return node;
}

// One slider per bounded number, one selector per choice; each writes its value into `step` and calls `changed`.
function control(step, key, field, changed) {
  const id = `param-${step.name}-${key}-${Math.random().toString(36).slice(2, 8)}`;
  const unit = field.unit ? ` ${field.unit}` : "";
  if (field.enum) {
    const select = el("select", { id, dataset: { param: key } },
      ...field.enum.map((option) => el("option", { value: option }, filterLabel(option))));
    select.value = step.params[key];
    select.addEventListener("change", () => {
      step.params[key] = select.value;
      changed();
    });
    return el("label", { class: "param", for: id, title: field.description }, el("span", {}, filterLabel(key)), select);
  }
  const output = el("output", { for: id }, `${step.params[key]}${unit}`);
  const slider = el("input", {
    type: "range", id, min: field.minimum, max: field.maximum, step: field.step, value: step.params[key],
    dataset: { param: key }, "aria-label": `${filterLabel(step.name)}: ${filterLabel(key)}`,
  });
  slider.addEventListener("input", () => {
    step.params[key] = Number(slider.value);
    output.textContent = `${slider.value}${unit}`;
    changed();
  });
  return el("label", { class: "param", for: id, title: field.description },
    el("span", {}, filterLabel(key)), slider, output);
}
