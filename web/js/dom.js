// Building the pages' elements, and the formats their numbers and dates are shown in.

// An element with attributes and children; `style` takes an object of properties (custom ones included) set
// through the CSSOM, which a strict Content-Security-Policy allows where a style attribute would not be.
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs)) {
    if (key === "class") node.className = value;
    else if (key === "dataset") Object.assign(node.dataset, value);
    else if (key === "style") {
      for (const [property, setting] of Object.entries(value)) node.style.setProperty(property, setting);
    } else node.setAttribute(key, value);
  }
  node.append(...children.filter((c) => c !== null && c !== undefined));
  return node;
}

export const byId = (id) => document.getElementById(id);

// The server's times are UTC, with or without their zone.
const instant = (iso) => new Date(iso.endsWith("Z") || iso.includes("+") ? iso : `${iso}Z`);

export const fmt = {
  percent: (v) => `${Math.round(v * 100)}%`,
  mm: (v) => (v === null || v === undefined ? "–" : v.toFixed(1)),
  metres: (v) => v.toFixed(3),
  date: (iso) => instant(iso).toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short" }),
  // To the second, for a review record: two changes a few seconds apart must read apart.
  dateSeconds: (iso) => instant(iso).toLocaleString(undefined, { dateStyle: "medium", timeStyle: "medium" }),
  count: (n, word) => `${n} ${word}${n === 1 ? "" : "s"}`,
};

export const chip = (status) => el("span", { class: `chip status-${status.replace(/[^a-z-]/gi, "")}` }, status);

// A <dl> of [term, value] pairs.
export function facts(dl, entries) {
  dl.replaceChildren(...entries.flatMap(([term, value]) => [el("dt", {}, term), el("dd", {}, value)]));
}

export function showError(error) {
  const banner = el("p", { class: "notice error", role: "alert" }, `Could not load: ${error.message}`);
  document.querySelector("main").prepend(banner);
}
