// The flight page's enhancement panel: a filter chain built from the registry's schemas, a live before/after preview,
// the flight's default chain, processing runs with progress, and the comparison of two runs.
// Loaded after app.js, whose `api` (JSON calls with the session and CSRF header) and `el` it uses.
"use strict";

(() => {
  const panel = () => document.getElementById("filter-panel");
  const $ = (id) => document.getElementById(id);
  const csrf = () => {
    const found = document.cookie.split("; ").find((c) => c.startsWith("iiw_csrf="));
    return found ? decodeURIComponent(found.slice("iiw_csrf=".length)) : "";
  };

  const filters = { catalogue: new Map(), detectors: [], chain: [], flightId: null, frameIndex: null };
  const preview = { busy: false, dirty: false, url: null, cache: new Map(), requests: 0 };
  const CACHE_SIZE = 40;

  // ---- Start: wait for app.js to show a frame, then follow every frame it shows --------------------------------

  document.addEventListener("DOMContentLoaded", () => {
    if (!panel()) return;
    const frame = document.getElementById("frame");
    new MutationObserver(() => followFrame(frame.getAttribute("src"))).observe(frame, { attributeFilter: ["src"] });
    followFrame(frame.getAttribute("src"));
  });

  // app.js sets the frame's src to /api/flights/{id}/frames/{index}/(image|overlay).
  function followFrame(src) {
    const match = /\/api\/flights\/(\d+)\/frames\/(\d+)\//.exec(src || "");
    if (!match) return;
    const [flightId, frameIndex] = [Number(match[1]), Number(match[2])];
    const first = filters.flightId === null;
    filters.flightId = flightId;
    if (frameIndex === filters.frameIndex) return;
    filters.frameIndex = frameIndex;
    if (first) start().catch((error) => status(`Enhancement unavailable: ${error.message}`, true));
    else requestPreview();
  }

  async function start() {
    const [entries, saved] = await Promise.all([
      api("/api/pipelines"), api(`/api/flights/${filters.flightId}/default-chain`),
    ]);
    for (const entry of entries) {
      if (entry.kind === "filter") filters.catalogue.set(entry.name, entry);
      else filters.detectors.push(entry.name);
    }
    filters.chain = saved.chain.filter((step) => filters.catalogue.has(step.name));
    setupControls();
    renderChain();
    panel().hidden = false;
    requestPreview();
    loadRuns();
  }

  function setupControls() {
    const add = $("filter-add");
    add.replaceChildren(el("option", { value: "" }, "Add a filter…"),
      ...[...filters.catalogue.values()].map((entry) => el("option", { value: entry.name, title: entry.summary },
        `${label(entry.name)}${entry.inputs.includes("right") ? " (stereo)" : ""}`)));
    add.addEventListener("change", () => {
      if (!add.value) return;
      filters.chain.push({ name: add.value, params: defaults(filters.catalogue.get(add.value)) });
      add.value = "";
      renderChain();
      requestPreview();
    });
    $("filter-detector").replaceChildren(el("option", { value: "" }, "no detector"),
      ...filters.detectors.map((name) => el("option", { value: name }, name)));
    $("filter-detector").addEventListener("change", requestPreview);
    $("filter-split").addEventListener("input", (event) => setSplit(Number(event.target.value)));
    $("filter-save").addEventListener("click", saveDefault);
    $("filter-process").addEventListener("click", startRun);
    $("runs-compare").addEventListener("click", compareRuns);
    setSplit(Number($("filter-split").value));
  }

  // ---- The chain and its sliders, generated from each filter's JSON schema -------------------------------------

  const label = (name) => name.replace(/_/g, " ");

  function defaults(entry) {
    return Object.fromEntries(Object.entries(entry.params.properties).map(([key, field]) => [key, field.default]));
  }

  function renderChain() {
    const list = $("filter-chain");
    list.replaceChildren(...filters.chain.map((step, position) => stepCard(step, position)));
    $("filter-chain-empty").hidden = filters.chain.length > 0;
  }

  function stepCard(step, position) {
    const entry = filters.catalogue.get(step.name);
    const move = (delta) => {
      const target = position + delta;
      if (target < 0 || target >= filters.chain.length) return;
      [filters.chain[position], filters.chain[target]] = [filters.chain[target], filters.chain[position]];
      renderChain();
      requestPreview();
    };
    const remove = () => { filters.chain.splice(position, 1); renderChain(); requestPreview(); };
    const head = el("div", { class: "step-head" },
      el("strong", {}, `${position + 1}. ${label(step.name)}`),
      entry.inputs.includes("right") ? el("span", { class: "tag" }, "stereo") : null,
      el("span", { class: "step-buttons" },
        button("↑", "Earlier in the chain", () => move(-1)), button("↓", "Later in the chain", () => move(1)),
        button("✕", "Remove", remove)));
    const fields = Object.entries(entry.params.properties).map(([key, field]) => control(step, key, field));
    return el("li", { class: "step", dataset: { filter: step.name } }, head,
      el("p", { class: "muted step-summary" }, entry.summary), ...fields);
  }

  function button(text, title, onClick) {
    const node = el("button", { type: "button", class: "small", title, "aria-label": title }, text);
    node.addEventListener("click", onClick);
    return node;
  }

  // One slider per bounded number (range, step, unit and help from the schema), one selector per choice.
  function control(step, key, field) {
    const id = `param-${step.name}-${key}-${Math.random().toString(36).slice(2, 8)}`;
    const unit = field.unit ? ` ${field.unit}` : "";
    if (field.enum) {
      const select = el("select", { id, dataset: { param: key } },
        ...field.enum.map((option) => el("option", { value: option }, label(option))));
      select.value = step.params[key];
      select.addEventListener("change", () => { step.params[key] = select.value; requestPreview(); });
      return el("label", { class: "param", for: id, title: field.description }, el("span", {}, label(key)), select);
    }
    const output = el("output", { for: id }, `${step.params[key]}${unit}`);
    const slider = el("input", {
      type: "range", id, min: field.minimum, max: field.maximum, step: field.step, value: step.params[key],
      dataset: { param: key }, "aria-label": `${label(step.name)}: ${label(key)}`,
    });
    slider.addEventListener("input", () => {
      step.params[key] = Number(slider.value);
      output.textContent = `${slider.value}${unit}`;
      requestPreview();
    });
    return el("label", { class: "param", for: id, title: field.description },
      el("span", {}, label(key)), slider, output);
  }

  // ---- The preview: one request at a time; changes made meanwhile are sent together when it returns -------------

  function previewBody() {
    const detector = $("filter-detector").value;
    return JSON.stringify({
      chain: filters.chain.map((step) => ({ name: step.name, params: step.params })),
      format: "jpeg",
      detector: detector ? { name: detector, params: {} } : null,
    });
  }

  function requestPreview() {
    if (filters.frameIndex === null || !filters.catalogue.size) return;
    $("filter-before").src = `/api/flights/${filters.flightId}/frames/${filters.frameIndex}/image`;
    if (preview.busy) { preview.dirty = true; return; }
    sendPreview();
  }

  async function sendPreview() {
    const body = previewBody();
    const key = `${filters.frameIndex}|${body}`;
    preview.busy = true;
    preview.dirty = false;
    try {
      const cached = preview.cache.get(key);
      if (cached) {
        showPreview(cached, "cached");
      } else {
        const started = performance.now();
        const response = await fetch(`/api/flights/${filters.flightId}/frames/${filters.frameIndex}/preview`, {
          method: "POST", body, headers: { "Content-Type": "application/json", "X-CSRF-Token": csrf() },
        });
        if (!response.ok) {
          const detail = await response.json().catch(() => ({}));
          const message = Array.isArray(detail.detail) ? detail.detail.map((d) => d.msg).join("; ") : detail.detail;
          status(message || `${response.status} ${response.statusText}`, true);
        } else {
          const blob = await response.blob();
          const shown = {
            url: URL.createObjectURL(blob), detections: response.headers.get("X-Detection-Count"),
            timing: `${Math.round(performance.now() - started)} ms`,
          };
          remember(key, shown);
          showPreview(shown, "");
        }
      }
    } catch (error) {
      status(`Preview failed: ${error.message}`, true);
    } finally {
      preview.busy = false;
      if (preview.dirty) sendPreview();
    }
  }

  function remember(key, shown) {
    preview.cache.set(key, shown);
    while (preview.cache.size > CACHE_SIZE) {
      const [oldest, value] = preview.cache.entries().next().value;
      preview.cache.delete(oldest);
      if (value.url !== preview.url) URL.revokeObjectURL(value.url);
    }
  }

  function showPreview(shown, note) {
    preview.requests += 1;
    preview.url = shown.url;
    const after = $("filter-after");
    after.src = shown.url;
    after.dataset.version = String(preview.requests);
    const steps = filters.chain.length ? filters.chain.map((s) => label(s.name)).join(" → ") : "no filters";
    const detections = shown.detections === null || shown.detections === undefined ? ""
      : ` · ${shown.detections} detection${shown.detections === "1" ? "" : "s"}`;
    status(`Frame ${filters.frameIndex + 1}: ${steps}${detections} · ${note || shown.timing}`, false);
  }

  function status(message, isError) {
    const line = $("filter-status");
    line.textContent = message;
    line.classList.toggle("error", Boolean(isError));
  }

  // Before on the left of the divider, after on its right.
  function setSplit(percent) {
    $("filter-after").style.clipPath = `inset(0 0 0 ${percent}%)`;
    $("filter-divider").style.left = `${percent}%`;
  }

  // ---- Default chain, runs, comparison ---------------------------------------------------------------------------

  const chainBody = () => filters.chain.map((step) => ({ name: step.name, params: step.params }));

  async function saveDefault() {
    try {
      const saved = await api(`/api/flights/${filters.flightId}/default-chain`, { method: "PUT", body: { chain: chainBody() } });
      runMessage(`Saved as this flight's default chain (${saved.chain.length} filter${saved.chain.length === 1 ? "" : "s"}).`);
    } catch (error) {
      runMessage(`Could not save: ${error.message}`, true);
    }
  }

  async function startRun() {
    const detector = $("filter-detector").value || "baseline";
    try {
      const run = await api(`/api/flights/${filters.flightId}/runs`, {
        method: "POST", body: { chain: chainBody(), detector },
      });
      runMessage(`Run ${run.number} started.`);
      followRun(run.number);
    } catch (error) {
      runMessage(`Could not start a run: ${error.message}`, true);
    }
  }

  async function followRun(number) {
    const bar = $("run-progress");
    bar.hidden = false;
    for (;;) {
      const run = await api(`/api/flights/${filters.flightId}/runs/${number}`);
      bar.max = Math.max(1, run.frame_count);
      bar.value = run.frames_done;
      $("run-progress-label").textContent = `Run ${number}: ${run.frames_done} / ${run.frame_count} frames`;
      if (run.status !== "running") {
        bar.hidden = true;
        $("run-progress-label").textContent = "";
        if (run.status === "complete") {
          runMessage(`Run ${number} complete: ${run.finding_count} findings. The findings list shows the latest ` +
            "complete run; reload the page to review it.");
        } else {
          runMessage(`Run ${number} failed: ${run.error}`, true);
        }
        await loadRuns();
        return;
      }
      await new Promise((resolve) => setTimeout(resolve, 500));
    }
  }

  function runMessage(message, isError) {
    const line = $("run-message");
    line.textContent = message;
    line.classList.toggle("error", Boolean(isError));
    line.hidden = false;
  }

  async function loadRuns() {
    const runs = await api(`/api/flights/${filters.flightId}/runs`);
    const complete = runs.filter((r) => r.status === "complete");
    $("runs").querySelector("tbody").replaceChildren(...runs.map((run) => {
      const chain = run.pipeline.filters.map((s) => label(s.name)).join(" → ") || "none";
      const usable = run.status === "complete";
      const pick = (group, checked) => el("input", Object.assign({
        type: "radio", name: group, value: String(run.number), "aria-label": `${group} run ${run.number}`,
      }, usable ? {} : { disabled: "" }, checked ? { checked: "" } : {}));
      const last = complete[complete.length - 1];
      const previous = complete[complete.length - 2] || last;
      return el("tr", { dataset: { run: run.number } },
        el("td", { class: "num" }, String(run.number)), el("td", {}, run.status),
        el("td", {}, chain), el("td", {}, run.pipeline.detector.name),
        el("td", { class: "num" }, usable ? String(run.finding_count) : "–"),
        el("td", {}, pick("base", previous && run.number === previous.number)),
        el("td", {}, pick("other", last && run.number === last.number)));
    }));
    $("runs-compare").disabled = complete.length < 2;
  }

  async function compareRuns() {
    const base = document.querySelector("input[name=base]:checked");
    const other = document.querySelector("input[name=other]:checked");
    if (!base || !other) return;
    try {
      const result = await api(`/api/flights/${filters.flightId}/runs/compare?base=${base.value}&other=${other.value}`);
      $("run-comparison-summary").textContent = `Run ${other.value} against run ${base.value} (matched within ` +
        `${Math.round(result.gate_m * 1000)} mm): ${result.matched.length} kept, ${result.gained.length} gained, ` +
        `${result.lost.length} lost.`;
      const row = (change, f) => el("tr", { class: change },
        el("td", {}, change), el("td", {}, `F${f.id}`), el("td", {}, f.kind),
        el("td", { class: "num" }, `${Math.round(f.confidence * 100)}%`),
        el("td", { class: "num" }, f.length_mm === null ? "–" : f.length_mm.toFixed(1)),
        el("td", { class: "num" }, f.position.map((v) => v.toFixed(3)).join(", ")));
      $("run-comparison").querySelector("tbody").replaceChildren(
        ...result.gained.map((f) => row("gained", f)), ...result.lost.map((f) => row("lost", f)));
      $("run-comparison").hidden = false;
    } catch (error) {
      runMessage(`Could not compare: ${error.message}`, true);
    }
  }
})();
