// Zoom and pan of the frame viewer: the wheel or a pinch zooms about the pointer, the buttons and + / - about the
// centre, a drag pans, "fit" (or a double click) shows the whole frame again. One transform moves the image and
// its boxes together; the zoom stays as the inspector steps through the frames.

import { byId } from "./dom.js";
import { onKey } from "./keyboard.js";

const MAX_ZOOM = 8;
const STEP = 1.5;

export function setupFrameZoom() {
  const box = byId("frame-box");
  const zoom = { scale: 1, x: 0, y: 0, pointers: new Map(), pinch: null };
  const apply = () => {
    // Keep the frame covering the box: no empty margin appears however it is dragged.
    const { width, height } = box.getBoundingClientRect();
    zoom.x = Math.min(0, Math.max(width * (1 - zoom.scale), zoom.x));
    zoom.y = Math.min(0, Math.max(height * (1 - zoom.scale), zoom.y));
    byId("frame-stage").style.setProperty("transform", `translate(${zoom.x}px, ${zoom.y}px) scale(${zoom.scale})`);
    byId("frame-zoom-level").textContent = `${Math.round(zoom.scale * 100)}%`;
    box.dataset.zoom = zoom.scale.toFixed(3);
  };
  // Zoom by `factor` keeping the point (px, py) of the box (CSS pixels from its corner) where it is.
  const zoomAt = (factor, px, py) => {
    const scale = Math.min(MAX_ZOOM, Math.max(1, zoom.scale * factor));
    zoom.x = px - ((px - zoom.x) * scale) / zoom.scale;
    zoom.y = py - ((py - zoom.y) * scale) / zoom.scale;
    zoom.scale = scale;
    apply();
  };
  const atCentre = (factor) => {
    const { width, height } = box.getBoundingClientRect();
    zoomAt(factor, width / 2, height / 2);
  };
  const local = (event) => {
    const rect = box.getBoundingClientRect();
    return [event.clientX - rect.left, event.clientY - rect.top];
  };
  const fit = () => {
    Object.assign(zoom, { scale: 1, x: 0, y: 0 });
    apply();
  };

  box.addEventListener(
    "wheel",
    (event) => {
      event.preventDefault();
      zoomAt(Math.exp(-event.deltaY * 0.0015), ...local(event));
    },
    { passive: false },
  );
  box.addEventListener("pointerdown", (event) => {
    box.setPointerCapture(event.pointerId);
    zoom.pointers.set(event.pointerId, local(event));
    zoom.pinch = zoom.pointers.size === 2 ? spread(zoom.pointers) : null;
    box.classList.add("panning");
  });
  box.addEventListener("pointermove", (event) => {
    const last = zoom.pointers.get(event.pointerId);
    if (!last) return;
    const now = local(event);
    zoom.pointers.set(event.pointerId, now);
    if (zoom.pointers.size === 2 && zoom.pinch) {
      const next = spread(zoom.pointers);
      zoomAt(next.distance / zoom.pinch.distance, ...next.centre);
      zoom.pinch = next;
    } else if (zoom.pointers.size === 1) {
      zoom.x += now[0] - last[0];
      zoom.y += now[1] - last[1];
      apply();
    }
  });
  const release = (event) => {
    zoom.pointers.delete(event.pointerId);
    zoom.pinch = null;
    if (!zoom.pointers.size) box.classList.remove("panning");
  };
  box.addEventListener("pointerup", release);
  box.addEventListener("pointercancel", release);
  box.addEventListener("dblclick", fit);
  byId("frame-zoom-in").addEventListener("click", () => atCentre(STEP));
  byId("frame-zoom-out").addEventListener("click", () => atCentre(1 / STEP));
  byId("frame-zoom-reset").addEventListener("click", fit);
  onKey(["+", "="], () => atCentre(STEP));
  onKey(["-"], () => atCentre(1 / STEP));
  new ResizeObserver(apply).observe(box);
}

// Two pointers' distance apart and their midpoint.
function spread(pointers) {
  const [[ax, ay], [bx, by]] = [...pointers.values()];
  return { distance: Math.max(1, Math.hypot(bx - ax, by - ay)), centre: [(ax + bx) / 2, (ay + by) / 2] };
}
