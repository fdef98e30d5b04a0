// A modal question before an action that changes what a flight reports: a title, what will happen (the caller's
// nodes, fields included, read back by the caller once confirmed) and two answers.

import { el } from "./dom.js";

// Resolves true when `confirm` was pressed, false on Cancel or Escape; the dialog is gone by then.
export function confirmDialog({ id, title, body, confirm, cancel = "Cancel" }) {
  const yes = el("button", { type: "submit", class: "button primary", value: "yes", id: `${id}-confirm` }, confirm);
  const no = el("button", { type: "button", class: "button", id: `${id}-cancel` }, cancel);
  const heading = el("h2", { id: `${id}-title` }, title);
  const dialog = el(
    "dialog",
    { class: "confirm-dialog", id, "aria-labelledby": heading.id },
    el("form", { method: "dialog" }, heading, ...body, el("div", { class: "dialog-actions" }, no, yes)),
  );
  // The page's single-key shortcuts (keyboard.js listen on document) must not act behind the dialog.
  dialog.addEventListener("keydown", (event) => event.stopPropagation());
  no.addEventListener("click", () => dialog.close("no"));
  document.body.append(dialog);
  return new Promise((resolve) => {
    dialog.addEventListener("close", () => {
      resolve(dialog.returnValue === "yes");
      dialog.remove();
    });
    dialog.showModal();
  });
}
