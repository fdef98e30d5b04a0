// The sign-in page: the form posts the name and password, then goes on to the page that sent the browser here.

import { api } from "./api.js";
import { byId } from "./dom.js";

// Only a path on this console, never another site: "//host" and "/\host" are other sites to a browser, so the
// address is resolved as the browser would and kept only when it stays on this origin.
const sameSite = (next) => {
  if (!next || !next.startsWith("/")) return false;
  try {
    return new URL(next, window.location.origin).origin === window.location.origin && !/[\\\s]/.test(next);
  } catch {
    return false;
  }
};

export function loginPage() {
  byId("login-form").addEventListener("submit", async (event) => {
    event.preventDefault();
    const error = byId("login-error");
    error.hidden = true;
    try {
      await api("/api/auth/login", {
        method: "POST",
        body: { name: byId("login-name").value, password: byId("login-password").value },
      });
      const next = new URLSearchParams(window.location.search).get("next");
      window.location.href = sameSite(next) ? next : "/";
    } catch (failure) {
      error.textContent = failure.message;
      error.hidden = false;
    }
  });
}
