// Who is signed in: the name and role in the top bar, the sign-out button, and what the role allows.

import { api } from "./api.js";
import { byId, el } from "./dom.js";

const ROLES = ["viewer", "inspector", "lead", "admin"];

// Whether `me` (an /api/auth/me answer) holds `role` or a higher one.
export const atLeast = (me, role) => ROLES.indexOf(me.role) >= ROLES.indexOf(role);

// Shows the signed-in account in the top bar, hides the controls its role may not use (those marked
// data-needs="<role>" in the page), and returns it.
export async function showUser() {
  const me = await api("/api/auth/me");
  for (const control of document.querySelectorAll("[data-needs]")) {
    if (!atLeast(me, control.dataset.needs)) control.hidden = true;
  }
  const out = el("button", { type: "button", class: "link", id: "sign-out" }, "Sign out");
  out.addEventListener("click", async () => {
    await api("/api/auth/logout", { method: "POST" });
    window.location.href = "/login";
  });
  byId("user-box").replaceChildren(el("span", { class: "user", id: "user-name" }, `${me.name} · ${me.role}`), out);
  return me;
}
