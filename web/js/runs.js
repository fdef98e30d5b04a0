// The enhancement chain as the flight's default, processing the whole flight with it (a run, with progress), the
// flight's runs (the reported one and the candidates), a lead's promotion of a candidate, and the comparison of two
// complete runs (findings kept, gained and lost). A new run is a candidate that changes nothing the flight shows
// until a lead promotes it; processing a flight that has reviews asks first, and offers a lead "promote when done".
//
// Emits (on document):
//   run-promoted {run}   run number `run` is now the flight's reported run (its findings list, reviews carried).
// Listens: enhancement-changed (the chain and detector a run uses).

import { api } from "./api.js";
import { confirmDialog } from "./confirm-dialog.js";
import { byId, el, fmt } from "./dom.js";
import { emit, on } from "./events.js";
import { filterLabel } from "./filter-chain.js";
import { atLeast } from "./user.js";

const RUN_POLL_MS = 500;
// A run started with "promote" is promoted just after it completes: polls to wait for that before giving up.
const PROMOTION_POLLS = 20;

// `me`: the signed-in account; a lead may promote.
export function setupRuns(flight, me) {
  const panel = { flight, lead: atLeast(me, "lead") };
  const chosen = { chain: [], detector: null };
  on("enhancement-changed", ({ chain, detector }) => Object.assign(chosen, { chain, detector }));
  byId("filter-save").addEventListener("click", () => saveDefault(flight, chosen.chain));
  byId("filter-process").addEventListener("click", () => startRun(panel, chosen));
  byId("runs-compare").addEventListener("click", () => compareRuns(flight));
  return loadRuns(panel);
}

function runMessage(message, isError) {
  const line = byId("run-message");
  line.textContent = message;
  line.classList.toggle("error", Boolean(isError));
  line.hidden = false;
}

const plural = fmt.count;

async function saveDefault(flight, chain) {
  try {
    const saved = await api(`/api/flights/${flight.id}/default-chain`, { method: "PUT", body: { chain } });
    runMessage(`Saved as this flight's default chain (${plural(saved.chain.length, "filter")}).`);
  } catch (error) {
    runMessage(`Could not save: ${error.message}`, true);
  }
}

const isReviewed = (f) => f.disposition !== null || f.severity !== null || f.notes !== null;

async function startRun(panel, { chain, detector }) {
  try {
    const promote = await askToProcess(panel);
    if (promote === null) return;
    const run = await api(`/api/flights/${panel.flight.id}/runs`, {
      method: "POST",
      body: { chain, detector: detector || "baseline", promote },
    });
    runMessage(`Run ${run.number} started${promote ? "; it becomes the reported run when done" : ""}.`);
    followRun(panel, run.number, promote);
  } catch (error) {
    runMessage(`Could not start a run: ${error.message}`, true);
  }
}

// On a flight with reviews, whether to go on: null to stop, else whether to promote the run once it completes
// (a lead's choice). A flight without reviews starts a candidate at once.
async function askToProcess(panel) {
  const reviewed = (await api(`/api/flights/${panel.flight.id}/findings`)).filter(isReviewed).length;
  if (!reviewed) return false;
  const promote = el("input", { type: "checkbox", id: "run-promote-when-done" });
  const body = [
    el(
      "p",
      {},
      `This flight has ${plural(reviewed, "reviewed finding")}. Processing it again creates a candidate run: it ` +
        "changes nothing the flight shows (findings, reviews, reports) until a lead promotes it.",
    ),
  ];
  if (panel.lead) {
    body.push(
      el(
        "label",
        { class: "toggle" },
        promote,
        " Promote when done: its findings become the flight's, reviews carry over to the matching ones",
      ),
    );
  }
  const go = await confirmDialog({ id: "process-dialog", title: "Process the flight again?", body, confirm: "Start" });
  return go ? promote.checked : null;
}

// `promote`: the run was started to be promoted once complete (then the page follows until it is).
async function followRun(panel, number, promote) {
  const bar = byId("run-progress");
  const label = byId("run-progress-label");
  bar.hidden = false;
  let promotionPolls = PROMOTION_POLLS;
  for (;;) {
    const run = await api(`/api/flights/${panel.flight.id}/runs/${number}`);
    bar.max = Math.max(1, run.frame_count);
    bar.value = run.frames_done;
    label.textContent = `Run ${number}: ${run.frames_done} / ${run.frame_count} frames`;
    const awaitingPromotion = promote && run.status === "complete" && !run.reported && promotionPolls-- > 0;
    if (run.status !== "running" && !awaitingPromotion) {
      bar.hidden = true;
      label.textContent = "";
      if (run.status === "complete") {
        runMessage(
          `Run ${number} complete: ${plural(run.finding_count, "finding")}. ` +
            (run.reported
              ? "It is now the reported run: the findings list shows it, with the reviews carried over."
              : "It is a candidate: the findings list keeps the reported run until a lead promotes it."),
        );
        if (run.reported) emit("run-promoted", { run: number });
      } else {
        runMessage(`Run ${number} failed: ${run.error}`, true);
      }
      await loadRuns(panel);
      return;
    }
    await new Promise((resolve) => setTimeout(resolve, RUN_POLL_MS));
  }
}

// Asks, saying what promotion does to the findings list, then promotes; `reported`: the run reported now.
async function promoteRun(panel, run, reported) {
  const id = panel.flight.id;
  const [now, then] = await Promise.all([
    api(`/api/flights/${id}/findings`),
    api(`/api/flights/${id}/findings?run=${run.number}`),
  ]);
  const confirmed = await confirmDialog({
    id: "promote-dialog",
    title: `Promote run ${run.number}?`,
    body: [
      el(
        "p",
        {},
        `The flight reports ${plural(now.length, "finding")} now${reported ? ` (run ${reported.number})` : ""}; ` +
          `run ${run.number} reports ${plural(then.length, "finding")}.`,
      ),
      el(
        "p",
        {},
        `Run ${run.number} becomes what the flight reports: its findings list, exports and report. Dispositions, ` +
          `severities and notes carry over to the matching findings of run ${run.number}; findings it did not ` +
          'find again stay listed with their reviews, marked "not found again".',
      ),
    ],
    confirm: `Promote run ${run.number}`,
  });
  if (!confirmed) return;
  const done = await api(`/api/flights/${id}/runs/${run.number}/promote`, { method: "POST" });
  runMessage(
    `Run ${run.number} is now the reported run (was run ${done.previous}): ` +
      `${plural(done.carried, "review")} carried over, ${done.not_found_again} not found again.`,
  );
  emit("run-promoted", { run: run.number });
  await loadRuns(panel);
}

// The runs, each with a base and an other radio (the two latest complete runs are picked), which one the flight
// reports, and for a lead a Promote button on each complete candidate.
async function loadRuns(panel) {
  const runs = await api(`/api/flights/${panel.flight.id}/runs`);
  const complete = runs.filter((r) => r.status === "complete");
  const last = complete[complete.length - 1];
  const previous = complete[complete.length - 2] || last;
  const reported = runs.find((r) => r.reported);
  byId("runs").querySelector("tbody").replaceChildren(
    ...runs.map((run) => {
      const usable = run.status === "complete";
      const pick = (group, checked) =>
        el("input", {
          type: "radio", name: group, value: String(run.number), "aria-label": `${group} run ${run.number}`,
          ...(usable ? {} : { disabled: "" }), ...(checked ? { checked: "" } : {}),
        });
      const promotable = panel.lead && usable && !run.reported;
      const promote = promotable ? el("button", { type: "button", class: "small promote" }, "Promote") : null;
      const failed = (error) => runMessage(`Could not promote run ${run.number}: ${error.message}`, true);
      if (promote) promote.addEventListener("click", () => promoteRun(panel, run, reported).catch(failed));
      return el(
        "tr",
        { dataset: { run: run.number }, class: run.reported ? "reported" : "" },
        el("td", { class: "num" }, String(run.number)),
        el("td", {}, run.status),
        el("td", { class: "role" }, run.reported ? "reported" : "candidate"),
        el("td", {}, run.pipeline.filters.map((s) => filterLabel(s.name)).join(" → ") || "none"),
        el("td", {}, run.pipeline.detector.name),
        el("td", { class: "num" }, usable ? String(run.finding_count) : "–"),
        el("td", {}, pick("base", previous && run.number === previous.number)),
        el("td", {}, pick("other", last && run.number === last.number)),
        el("td", {}, promote),
      );
    }),
  );
  byId("runs-compare").disabled = complete.length < 2;
}

async function compareRuns(flight) {
  const base = document.querySelector("input[name=base]:checked");
  const other = document.querySelector("input[name=other]:checked");
  if (!base || !other) return;
  try {
    const query = `base=${base.value}&other=${other.value}`;
    const result = await api(`/api/flights/${flight.id}/runs/compare?${query}`);
    byId("run-comparison-summary").textContent =
      `Run ${other.value} against run ${base.value} (matched within ${Math.round(result.gate_m * 1000)} mm): ` +
      `${result.matched.length} kept, ${result.gained.length} gained, ${result.lost.length} lost.`;
    const row = (change, f) =>
      el(
        "tr",
        { class: change },
        el("td", {}, change),
        el("td", {}, `F${f.id}`),
        el("td", {}, f.kind),
        el("td", { class: "num" }, `${Math.round(f.confidence * 100)}%`),
        el("td", { class: "num" }, f.length_mm === null ? "–" : f.length_mm.toFixed(1)),
        el("td", { class: "num" }, f.position.map((v) => v.toFixed(3)).join(", ")),
      );
    byId("run-comparison").querySelector("tbody").replaceChildren(
      ...result.gained.map((f) => row("gained", f)),
      ...result.lost.map((f) => row("lost", f)),
    );
    byId("run-comparison").hidden = false;
  } catch (error) {
    runMessage(`Could not compare: ${error.message}`, true);
  }
}
