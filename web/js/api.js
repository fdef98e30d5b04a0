// The console's one way to the server: every call carries the session cookie, unsafe ones echo the CSRF cookie in
// the X-CSRF-Token header, and a 401 sends the browser to the sign-in page.

export class ApiError extends Error {
  constructor(message, status) {
    super(message);
    this.status = status;
  }
}

export function cookie(name) {
  const found = document.cookie.split("; ").find((c) => c.startsWith(`${name}=`));
  return found ? decodeURIComponent(found.slice(name.length + 1)) : "";
}

// The one line a failed answer says: FastAPI's validation errors joined, or a domain error's message.
async function failure(response) {
  const data = await response.json().catch(() => ({}));
  const detail = Array.isArray(data.detail) ? data.detail.map((d) => d.msg).join("; ") : data.detail;
  return new ApiError(detail || `${response.status} ${response.statusText}`, response.status);
}

// The raw answer of a call that succeeded, for bodies that are not JSON (images); throws ApiError otherwise.
export async function request(path, { method = "GET", body, accept = "application/json" } = {}) {
  const headers = { Accept: accept };
  if (method !== "GET") headers["X-CSRF-Token"] = cookie("iiw_csrf");
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const response = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  if (response.status === 401 && document.body.dataset.page !== "login") {
    window.location.href = `/login?next=${encodeURIComponent(window.location.pathname)}`;
    throw new ApiError("not signed in", 401);
  }
  if (!response.ok) throw await failure(response);
  return response;
}

// A JSON call: its decoded answer, null for 204.
export async function api(path, options = {}) {
  const response = await request(path, options);
  if (response.status === 204) return null;
  return response.json().catch(() => ({}));
}
