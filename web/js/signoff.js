// The lead's sign-off in the flight's head: who signed off, when and for which run; for a lead the button that
// signs (disabled, saying how many, while a reported finding has no disposition) with an editable statement; and
// for everyone a banner once the reviews or the reported run changed since the last sign-off.
//
// Listens: finding-changed, run-promoted (count the unreviewed findings again and ask whether the state changed).

import { api, request } from "./api.js";
import { byId, el, fmt } from "./dom.js";
import { confirmDialog } from "./confirm-dialog.js";
import { on } from "./events.js";
import { atLeast } from "./user.js";

const STATEMENT = "Inspection reviewed and the findings' dispositions accepted.";

const plural = fmt.count;

export async function showSignoff(flight, me) {
  const signoff = { flight, lead: atLeast(me, "lead"), total: 0, asked: 0 };
  const button = byId("signoff");
  button.hidden = !signoff.lead;
  button.addEventListener("click", () => signOff(signoff).catch((error) => showState(error.message, true)));
  const refresh = () => refreshSignoff(signoff).catch((error) => showState(error.message, true));
  on("finding-changed", refresh);
  on("run-promoted", refresh);
  await refresh();
}

function showState(text, isError = false) {
  const state = byId("signoff-state");
  state.textContent = text;
  state.classList.toggle("error", isError);
}

const signedLine = (s) => `Signed off by ${s.signed_by} at ${fmt.date(s.at)}${s.run === null ? "" : ` for run ${s.run}`}`;

// How many reported findings match `query` ("" or "&status=new"), whatever their number: the list's total header.
async function countFindings(flightId, query) {
  const response = await request(`/api/flights/${flightId}/findings?limit=1${query}`);
  return Number(response.headers.get("X-Total-Count"));
}

async function refreshSignoff(signoff) {
  const asked = ++signoff.asked;
  const id = signoff.flight.id;
  const [signoffs, total, unreviewed] = await Promise.all([
    api(`/api/flights/${id}/signoffs`),
    signoff.lead ? countFindings(id, "") : 0,
    signoff.lead ? countFindings(id, "&status=new") : 0,
  ]);
  if (asked !== signoff.asked) return; // a later change's answer is on its way
  signoff.total = total;
  const last = signoffs[signoffs.length - 1];
  showState(last ? signedLine(last) : "Not signed off");
  const banner = byId("signoff-changed");
  banner.hidden = !(last && last.changed);
  if (last && last.changed) {
    banner.textContent =
      `Changed since sign-off: the reviews or the reported run are no longer what ${last.signed_by} signed off ` +
      `at ${fmt.date(last.at)}; the report says so until a lead signs off again.`;
  }
  const button = byId("signoff");
  const pending = byId("signoff-pending");
  button.disabled = unreviewed > 0;
  button.title = unreviewed ? "Every reported finding needs a disposition first" : "Sign the reported run off";
  pending.textContent = `${plural(unreviewed, "finding")} unreviewed`;
  pending.hidden = !signoff.lead || unreviewed === 0;
}

async function signOff(signoff) {
  const id = signoff.flight.id;
  const runs = await api(`/api/flights/${id}/runs`);
  const reported = runs.find((r) => r.reported);
  const statement = el("textarea", { id: "signoff-statement", rows: "3", "aria-label": "Sign-off statement" });
  statement.value = STATEMENT;
  const run = reported ? `run ${reported.number}` : "the reported run";
  const confirmed = await confirmDialog({
    id: "signoff-dialog",
    title: `Sign off ${signoff.flight.name}?`,
    body: [
      el(
        "p",
        {},
        `You sign off ${run} and the reviews of its ${plural(signoff.total, "finding")}, each with a ` +
          "disposition. A later review or promotion shows as changed since sign-off.",
      ),
      el("label", { class: "dialog-field" }, "Statement, as the report will carry it", statement),
    ],
    confirm: "Sign off",
  });
  if (!confirmed) return;
  await api(`/api/flights/${id}/signoffs`, { method: "POST", body: { statement: statement.value } });
  await refreshSignoff(signoff);
}
