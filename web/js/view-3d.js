// The flight's 3D scene (its viser server, proxied under /scene/{id}/) in an iframe, with the legend of the status
// colours beside it. The view is this user's own: it turns to the finding selected here, puts its camera at the
// shown frame's pose (the button or v), shows the markers the queue's filter lets through, and a marker or a rivet
// clicked there selects it here. No one else's page or camera moves with it.
//
// Emits (on document):
//   finding-selected {findingId, jump: true}   a marker was clicked in the 3D view (documented in queue.js).
//   rivet-selected   {flightId, rivetId}       a rivet was clicked in the 3D view: the detail panel shows it
//                                               and its second opinion, and no finding is selected.
// Listens: finding-selected (turn to it), frame-shown (the frame "View in 3D" goes to), queue-filtered (the
// markers to show), rivet-selected.

import { api } from "./api.js";
import { byId, el } from "./dom.js";
import { emit, on } from "./events.js";
import { onKey } from "./keyboard.js";

const PICK_POLL_MS = 700;

export async function showScene(flight, vocabulary) {
  // filter: the queue's, which this user's markers follow (none yet: the queue starts with every finding).
  const scene = { flight, ready: false, framePosition: 0, selected: null, filter: {} };
  showLegend(vocabulary.statuses);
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
  on("rivet-selected", () => {
    scene.selected = null;
  });
  on("queue-filtered", ({ filter }) => {
    scene.filter = filter;
    if (scene.ready) sendFilter(scene);
  });

  const status = byId("scene-status");
  const viewer = byId("scene");
  // The viewer loads its client (megabytes of script) while the request below opens the scene on the server: its
  // WebSocket waits for that same scene, so neither waits for the other.
  viewer.src = `/scene/${flight.id}/`;
  try {
    const started = await api(`/api/flights/${flight.id}/scene`);
    if (viewer.getAttribute("src") !== started.url) viewer.src = started.url;
    scene.ready = true;
    status.textContent = "drag to orbit · click a marker or a rivet to open it";
    await sendFilter(scene);
    followPicks(scene);
  } catch (error) {
    viewer.removeAttribute("src");
    status.textContent = `unavailable: ${error.message}`;
  }
}

// One swatch per status, in the colour its markers and frame boxes are drawn in (style.css's --status-*).
function showLegend(statuses) {
  byId("status-legend").replaceChildren(
    ...statuses.map((name) =>
      el(
        "li",
        { dataset: { status: name } },
        el("span", { class: "swatch", style: { "--colour": `var(--status-${name})` } }),
        name,
      ),
    ),
  );
}

// This user's 3D markers follow the queue's filter.
async function sendFilter(scene) {
  try {
    await api(`/api/flights/${scene.flight.id}/scene/filter`, { method: "PUT", body: scene.filter });
  } catch (error) {
    byId("scene-status").textContent = `filter not applied: ${error.message}`;
  }
}

// A marker or a rivet clicked in this user's 3D view selects it here.
function followPicks(scene) {
  let first = true; // clicks made before this page opened are not this inspector's
  let seen = 0;
  const poll = async () => {
    try {
      const picked = await api(`/api/flights/${scene.flight.id}/scene/picked`);
      if (!first && picked.count > seen) {
        if (picked.rivet_id !== null) emit("rivet-selected", { flightId: scene.flight.id, rivetId: picked.rivet_id });
        else if (picked.finding_id !== null && picked.finding_id !== scene.selected) {
          emit("finding-selected", { findingId: picked.finding_id, jump: true });
        }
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
