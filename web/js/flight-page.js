// One flight's page: its head, and once the flight is ready the frame viewer, findings queue, selected finding with
// its review, the 3D scene and the enhancement panel. The parts talk through DOM events (see each emitter's head).

import { api } from "./api.js";
import { showComparison } from "./comparison.js";
import { byId } from "./dom.js";
import { showEnhancement } from "./enhancement.js";
import { showFindingDetail } from "./finding-detail.js";
import { emit, on } from "./events.js";
import { showFlightHead } from "./flight-head.js";
import { showFrames } from "./frame-view.js";
import { showHistory } from "./history.js";
import { showQueue } from "./queue.js";
import { setupReview } from "./review.js";
import { showScene } from "./view-3d.js";
import { setupSecondOpinion } from "./second-opinion.js";
import { showSignoff } from "./signoff.js";
import { showUser } from "./user.js";
import { loadVocabulary } from "./vocabulary.js";

function showNotice(message) {
  const notice = byId("not-ready");
  notice.textContent = message;
  notice.hidden = false;
}

export async function flightPage() {
  const me = await showUser();
  const ref = decodeURIComponent(window.location.pathname.split("/").filter(Boolean)[1]);
  let flight;
  try {
    flight = await api(`/api/flights/${encodeURIComponent(ref)}`);
  } catch (error) {
    byId("flight-name").textContent = "Flight not found";
    showNotice(error.message);
    return;
  }
  showFlightHead(flight);
  if (!flight.ready) {
    showNotice(`This flight is ${flight.status}; it is not ready for inspection yet.`);
    return;
  }
  byId("inspection").hidden = false;
  const vocabulary = await loadVocabulary();
  // Every part registers its listeners before its first await, so none misses another's first event.
  showEnhancement(flight, me);
  showFindingDetail(vocabulary);
  setupReview(me, vocabulary);
  showHistory(vocabulary);
  setupSecondOpinion(me);
  // A promotion changes what the flight reports, the head's counts among it.
  on("run-promoted", async () => showFlightHead(await api(`/api/flights/${flight.id}`)));
  await Promise.all([
    showFrames(flight),
    showQueue(flight, vocabulary),
    showScene(flight, vocabulary),
    showSignoff(flight, me),
    showComparison(flight, vocabulary),
    import("./report-metadata.js").then((report) => report.showReportSetup(flight, me)),
  ]);
  // A link to one finding (?finding=ID, as another flight's comparison gives) opens it once the page is drawn.
  const linked = Number(new URLSearchParams(window.location.search).get("finding"));
  if (linked) emit("finding-selected", { findingId: linked, jump: true });
}
