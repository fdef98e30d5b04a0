// The flight page's head: name, status and facts of the flight and the report downloads (the sign-off: signoff.js).

import { byId, chip, facts, fmt } from "./dom.js";

export function showFlightHead(f) {
  document.title = `${f.name} · IIW inspection console`;
  byId("flight-name").textContent = f.name;
  byId("flight-status").replaceWith(Object.assign(chip(f.status), { id: "flight-status" }));
  const camera = f.camera ? `${f.camera.width}×${f.camera.height} px, f ${f.camera.fy.toFixed(0)} px` : "–";
  const detector = f.pipeline && f.pipeline.detector ? f.pipeline.detector.name : "–";
  facts(byId("flight-facts"), [
    ["Structure", `${f.structure.kind} · ${f.structure.identifier}`],
    ["Recorded", `${fmt.date(f.recorded_at)}${f.recorded_from === "ingest" ? " (ingested; no recorded date)" : ""}`],
    ["Frames", String(f.counts.frames)],
    ["Detections", String(f.counts.detections)],
    ["Findings", String(f.counts.findings)],
    ["Camera", camera],
    ["Detector", detector],
    ["Fusion gate", `${(f.fusion_gate_m * 1000).toFixed(0)} mm`],
  ]);
  for (const format of ["pdf", "csv", "json"]) byId(`report-${format}`).href = `/api/flights/${f.id}/report.${format}`;
  showDomainWarning(f.domain_check);
}

// A recording unlike the structure surfaces the detectors were built for: its findings are not to be trusted.
function showDomainWarning(check) {
  const warning = byId("domain-warning");
  warning.hidden = !check || check.in_domain !== false;
  if (warning.hidden) return;
  warning.textContent =
    `This recording does not look like a structure surface the detectors were built for: only ` +
    `${check.frames_on_surface} of ${check.frames_checked} frames show one smooth surface (${check.rule}). ` +
    "Its findings are likely false alarms on other objects.";
}
