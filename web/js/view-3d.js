// The flight's 3D scene (its viser server, proxied under /scene/{id}/) in an iframe: it turns to the selected
// finding, puts its camera at the shown frame's pose (the button or v), and a marker clicked there selects its
// finding here.
//
// Emits (on document):
//   finding-selected {findingId, jump: true}   a marker was clicked in the 3D view (documented in queue.js).
// Listens: finding-selected (turn to it), frame-shown (the frame "View in 3D" goes to).

import { api } from "./api.js";
import { byId } from "./dom.js";
import { emit, on } from "./events.js";
import { onKey } from "./keyboard.js";

const PICK_POLL_MS = 700;

export async function showScene(flight) {
  const scene = { flight, ready: false, framePosition: 0, selected: null };
  const viewFrame = () => {
    if (scene.ready) api(`/api/flights/${flight.id}/scene/view-frame/${scene.framePosition}`, { method: "POST" });
  };
  byId("frame-view-3d").addEventListener("click", viewFrame);
  onKey(["v"], viewFrame);
  on("frame-shown", ({ position }) => {
    scene.framePosition = position;
  });
  on("finding-selected", ({ findingId }) => {
    scene.selected = findingId;
    if (scene.ready) api(`/api/flights/${flight.id}/scene/focus/${findingId}`, { method: "POST" }).catch(() => {});
  });

  const status = byId("scene-status");
  try {
    const started = await api(`/api/flights/${flight.id}/scene`);
    byId("scene").src = started.url;
    scene.ready = true;
    status.textContent = "drag to orbit · click a marker to select its finding";
    followPicks(scene);
  } catch (error) {
    status.textContent = `unavailable: ${error.message}`;
  }
}

// A marker clicked in the 3D view selects its finding here.
function followPicks(scene) {
  let first = true; // clicks made before this page opened are not this inspector's
  let seen = 0;
  const poll = async () => {
    try {
      const picked = await api(`/api/flights/${scene.flight.id}/scene/picked`);
      if (!first && picked.count > seen && picked.finding_id !== null && picked.finding_id !== scene.selected) {
        emit("finding-selected", { findingId: picked.finding_id, jump: true });
      }
      seen = picked.count;
      first = false;
    } catch (error) {
      if (error.status === 401) return;
    }
    setTimeout(poll, PICK_POLL_MS);
  };
  poll();
}
