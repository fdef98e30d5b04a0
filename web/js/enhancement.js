// The flight page's enhancement panel: a filter chain built from the registry's schemas, a live before/after
// preview of the shown frame, the flight's default chain, processing runs and their comparison. It starts with
// the first frame the viewer shows.

import { api } from "./api.js";
import { byId } from "./dom.js";
import { on } from "./events.js";
import { setupChain } from "./filter-chain.js";
import { enhancementStatus, setupPreview } from "./preview.js";
import { setupRuns } from "./runs.js";

// `me`: the signed-in account (a lead may promote runs).
export function showEnhancement(flight, me) {
  let frameIndex = null;
  on("frame-shown", ({ index }) => {
    const first = frameIndex === null;
    frameIndex = index;
    if (!first) return;
    const unavailable = (error) => enhancementStatus(`Enhancement unavailable: ${error.message}`, true);
    start(flight, me, () => frameIndex).catch(unavailable);
  });
}

// `shownFrame()`: the frame in the viewer now (it may change while the registry loads).
async function start(flight, me, shownFrame) {
  const [entries, saved] = await Promise.all([api("/api/pipelines"), api(`/api/flights/${flight.id}/default-chain`)]);
  const catalogue = new Map(entries.filter((e) => e.kind === "filter").map((e) => [e.name, e]));
  const detectors = entries.filter((e) => e.kind === "detector").map((e) => e.name);
  setupPreview(flight, shownFrame());
  const runs = setupRuns(flight, me);
  setupChain({ catalogue, detectors, chain: saved.chain.filter((step) => catalogue.has(step.name)) });
  byId("filter-panel").hidden = false;
  await runs;
}
