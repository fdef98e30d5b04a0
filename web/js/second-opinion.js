// A second opinion on the selected finding or rivet (o, or the button): every registered detector run on the frames
// that saw it. Each opinion shows first a compact summary, one row per
// detector: whether it flags the target (only hits of the target's class count), on how many frames, the
// classes of its other hits, and its measured reliability from the benchmarks; every frame's verdict with the
// crop the detector saw is one click further. Earlier opinions are listed newest first.
//
// Listens: finding-selected, rivet-selected (a rivet clicked in the 3D view: its opinions, and the button asks
// about it).

import { api } from "./api.js";
import { byId, el, fmt } from "./dom.js";
import { on } from "./events.js";
import { onKey } from "./keyboard.js";
import { reviewMessage } from "./review.js";
import { atLeast } from "./user.js";

const IDLE_LABEL = "Run every detector (o)";

export function setupSecondOpinion(me) {
  const canRun = atLeast(me, "inspector");
  let target = null; // {path} of the selected finding or rivet: what the opinions shown are about
  const button = byId("second-opinion-run");
  button.disabled = !canRun;
  const current = () => target;
  const run = async () => {
    if (target === null || !canRun) return;
    const asked = target;
    button.disabled = true;
    button.textContent = "Running every detector…";
    try {
      await api(`${asked.path}/second-opinions`, { method: "POST" });
      await showOpinions(asked, current);
    } catch (error) {
      reviewMessage(error.message, "error");
    } finally {
      button.disabled = false;
      button.textContent = IDLE_LABEL;
    }
  };
  button.addEventListener("click", run);
  onKey(["o"], run);
  const ask = (path) => {
    target = { path };
    byId("second-opinion").hidden = false;
    byId("second-opinions").replaceChildren();
    showOpinions(target, current);
  };
  on("finding-selected", ({ findingId }) => ask(`/api/findings/${findingId}`));
  on("rivet-selected", ({ rivetId }) => ask(`/api/rivets/${rivetId}`));
}

// Lists the opinions on `asked` unless another target was chosen (`current()`) while they loaded.
async function showOpinions(asked, current) {
  const opinions = await api(`${asked.path}/second-opinions`);
  if (current() !== asked) return;
  const none = el("p", { class: "muted" }, "No second opinion asked yet.");
  byId("second-opinions").replaceChildren(...(opinions.length ? opinions.slice().reverse().map(opinionBlock) : [none]));
}

const SUMMARY_COLUMNS = ["Detector", "Verdict", "Frames", "Best", "Also sees (not counted)", "Reliability"];
const FRAME_COLUMNS = ["Detector", "Frame", "Verdict", "Hits (class, confidence)", "Evidence"];

function opinionBlock(o) {
  return el(
    "div",
    { class: "opinion", dataset: { opinionId: o.id } },
    el("p", {}, el("strong", {}, o.headline), ` — ${o.requested_by}, ${fmt.date(o.at)}`),
    el("table", { class: "grid compact opinion-summary" },
      el("thead", {}, el("tr", {}, ...SUMMARY_COLUMNS.map((name) => el("th", {}, name)))),
      el("tbody", {}, ...o.detectors.map((d) => detectorRow(d, o.target_kind)))),
    el("details", { class: "opinion-frames" },
      el("summary", {}, `Every frame (${o.verdicts.length} verdicts) · ${o.summary}`),
      el("table", { class: "grid compact" },
        el("thead", {}, el("tr", {}, ...FRAME_COLUMNS.map((name) => el("th", {}, name)))),
        el("tbody", {}, ...o.verdicts.map((v) => frameRow(o, v))))),
  );
}

function detectorRow(d, kind) {
  const reliability = d.reliability
    ? el("span", { title: d.reliability.source }, `${d.reliability.metric} ${d.reliability.value.toFixed(2)}`)
    : el("span", { class: "muted" }, "not benchmarked");
  return el(
    "tr",
    { dataset: { detector: d.detector } },
    el("td", {}, d.detector),
    el("td", { class: d.flags ? "found" : "not-found" }, d.flags ? `flags a ${kind}` : `no ${kind}`),
    el("td", { class: "num" }, `${d.frames_flagged}/${d.frames}`),
    el("td", { class: "num" }, d.best_confidence === null ? "–" : fmt.percent(d.best_confidence)),
    el("td", { class: "other-kinds" }, d.other_kinds.length ? d.other_kinds.join(", ") : "–"),
    el("td", { class: "reliability" }, reliability),
  );
}

function frameRow(o, v) {
  const hits = v.evidence.hits.map((h) => `${h.kind} ${fmt.percent(h.confidence)}`).join(", ") || "–";
  return el(
    "tr",
    { dataset: { verdictDetector: v.detector } },
    el("td", {}, v.detector),
    el("td", { class: "num" }, String(v.frame_index + 1)),
    el("td", { class: v.found ? "found" : "not-found" }, v.found ? "flags it" : "does not flag it"),
    el("td", {}, hits),
    el("td", {}, el("img", {
      src: `/api/second-opinions/${o.id}/verdicts/${v.id}/evidence`,
      class: "evidence",
      loading: "lazy",
      alt: `${v.detector} on frame ${v.frame_index + 1}`,
    })),
  );
}
