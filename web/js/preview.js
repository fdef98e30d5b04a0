// The enhancement preview: the shown frame before and after the chain, split by a divider the inspector drags.
// One request at a time; changes made while it runs are sent together, as one request, when it returns. The last
// answers are kept, so going back to a setting shows at once.

import { ApiError, request } from "./api.js";
import { byId } from "./dom.js";
import { on } from "./events.js";
import { filterLabel } from "./filter-chain.js";

const CACHE_SIZE = 40;

// The status line of the enhancement panel; `isError` colours it.
export function enhancementStatus(message, isError) {
  const line = byId("filter-status");
  line.textContent = message;
  line.classList.toggle("error", Boolean(isError));
}

// Starts previewing frame `frameIndex` of `flight` and every frame shown after it.
export function setupPreview(flight, frameIndex) {
  const preview = {
    flight, frameIndex, chain: [], detector: null, busy: false, dirty: false, url: null, cache: new Map(), shown: 0,
  };
  const split = byId("filter-split");
  split.addEventListener("input", () => setSplit(Number(split.value)));
  setSplit(Number(split.value));
  on("frame-shown", ({ index }) => {
    if (index === preview.frameIndex) return;
    preview.frameIndex = index;
    requestPreview(preview);
  });
  on("enhancement-changed", ({ chain, detector }) => {
    Object.assign(preview, { chain, detector });
    requestPreview(preview);
  });
}

function requestPreview(preview) {
  byId("filter-before").src = `/api/flights/${preview.flight.id}/frames/${preview.frameIndex}/image`;
  if (preview.busy) {
    preview.dirty = true;
    return;
  }
  sendPreview(preview);
}

async function sendPreview(preview) {
  const detector = preview.detector ? { name: preview.detector, params: {} } : null;
  const body = { chain: preview.chain, format: "jpeg", detector };
  const key = `${preview.frameIndex}|${JSON.stringify(body)}`;
  preview.busy = true;
  preview.dirty = false;
  try {
    const cached = preview.cache.get(key);
    if (cached) {
      showPreview(preview, cached, "cached");
    } else {
      const started = performance.now();
      const path = `/api/flights/${preview.flight.id}/frames/${preview.frameIndex}/preview`;
      const response = await request(path, { method: "POST", body, accept: "image/jpeg" });
      const shown = {
        url: URL.createObjectURL(await response.blob()),
        detections: response.headers.get("X-Detection-Count"),
        timing: `${Math.round(performance.now() - started)} ms`,
      };
      remember(preview, key, shown);
      showPreview(preview, shown, "");
    }
  } catch (error) {
    enhancementStatus(error instanceof ApiError ? error.message : `Preview failed: ${error.message}`, true);
  } finally {
    preview.busy = false;
    if (preview.dirty) sendPreview(preview);
  }
}

function remember(preview, key, shown) {
  preview.cache.set(key, shown);
  while (preview.cache.size > CACHE_SIZE) {
    const [oldest, value] = preview.cache.entries().next().value;
    preview.cache.delete(oldest);
    if (value.url !== preview.url) URL.revokeObjectURL(value.url);
  }
}

function showPreview(preview, shown, note) {
  preview.shown += 1;
  preview.url = shown.url;
  const after = byId("filter-after");
  after.src = shown.url;
  after.dataset.version = String(preview.shown);
  const steps = preview.chain.length ? preview.chain.map((s) => filterLabel(s.name)).join(" → ") : "no filters";
  const count = shown.detections;
  const detections = count === null ? "" : ` · ${count} detection${count === "1" ? "" : "s"}`;
  enhancementStatus(`Frame ${preview.frameIndex + 1}: ${steps}${detections} · ${note || shown.timing}`, false);
}

// Before on the left of the divider, after on its right.
function setSplit(percent) {
  byId("filter-after").style.clipPath = `inset(0 0 0 ${percent}%)`;
  byId("filter-divider").style.left = `${percent}%`;
}
