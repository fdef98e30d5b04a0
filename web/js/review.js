// Reviewing the selected finding: a disposition (keys 1-7; 0 clears it), a severity (a/s/d; Backspace clears it)
// and notes (n; Ctrl+Enter saves, Escape leaves). A key acts on the finding selected when it is pressed and the
// selection stays there until the inspector moves on (j/k, a click), so 1 then s sets both on one finding.
// u (or Ctrl+Z) undoes this page's last change by sending the values it replaced, a new change in the history.
//
// Changes are sent one after another, each with the version the previous one left, so keys pressed faster than
// the server answers are all applied; a change refused as stale (someone else changed the finding) reloads it.
//
// Emits (on document):
//   finding-changed  {finding}   a review saved `finding` (its new version), or a refused one reloaded it.
//   finding-selected {findingId, jump: true}   an undo went back to a finding the inspector had moved on from.
// Listens: finding-selected, finding-shown, rivet-selected.

import { api } from "./api.js";
import { byId, el } from "./dom.js";
import { emit, on } from "./events.js";
import { onKey } from "./keyboard.js";
import { atLeast } from "./user.js";
import { DISPOSITION_KEYS, SEVERITY_KEYS } from "./vocabulary.js";

export function reviewMessage(text, kind = "") {
  const message = byId("review-message");
  message.textContent = text;
  message.className = `notice ${kind}`;
  message.hidden = !text;
}

export function setupReview(me, vocabulary) {
  const canReview = atLeast(me, "inspector");
  const reviews = { selected: null, known: new Map(), undo: [], queue: Promise.resolve() };
  const later = (step) => {
    reviews.queue = reviews.queue.then(step).catch((error) => reviewMessage(error.message, "error"));
  };
  const review = (changes) => {
    const id = reviews.selected;
    if (id !== null && canReview) later(() => saveReview(reviews, id, changes, { undoable: true }));
  };
  const undo = () => {
    if (!canReview) return;
    later(async () => {
      const last = reviews.undo.pop();
      if (!last) {
        reviewMessage("Nothing to undo on this page.");
        return;
      }
      if (last.id !== reviews.selected) emit("finding-selected", { findingId: last.id, jump: true });
      await saveReview(reviews, last.id, last.before, { undoable: false });
    });
  };
  const notes = byId("review-notes");
  const saveNotes = () => {
    review({ notes: notes.value });
    notes.blur();
  };

  byId("review-dispositions").replaceChildren(
    ...vocabulary.dispositions.map((d, i) => choice(DISPOSITION_KEYS[i], d.label, { disposition: d.name },
      () => review({ disposition: d.name }))),
    choice("0", "none", { disposition: "" }, () => review({ disposition: null })),
  );
  byId("review-severities").replaceChildren(
    ...Object.entries(SEVERITY_KEYS).map(([key, severity]) => choice(key, severity, { severity },
      () => review({ severity }))),
    choice("⌫", "none", { severity: "" }, () => review({ severity: null })),
  );
  byId("review-save-notes").addEventListener("click", saveNotes);
  for (const control of document.querySelectorAll("#review button, #review textarea")) control.disabled = !canReview;
  if (!canReview) reviewMessage(`You are signed in as a ${me.role}: you can read but not review.`);

  notes.addEventListener("keydown", (event) => {
    if (event.key === "Enter" && (event.ctrlKey || event.metaKey)) {
      event.preventDefault();
      saveNotes();
    }
    if (event.key === "Escape") notes.blur();
  });
  vocabulary.dispositions.forEach((d, i) => onKey([DISPOSITION_KEYS[i]], () => review({ disposition: d.name })));
  onKey(["0"], () => review({ disposition: null }));
  for (const [key, severity] of Object.entries(SEVERITY_KEYS)) onKey([key], () => review({ severity }));
  onKey(["Backspace"], (event) => {
    event.preventDefault();
    review({ severity: null });
  });
  onKey(["u", "Ctrl+z"], (event) => {
    event.preventDefault();
    undo();
  });
  onKey(["n"], (event) => {
    if (reviews.selected === null) return;
    event.preventDefault();
    notes.focus();
  });

  on("finding-selected", ({ findingId }) => {
    reviews.selected = findingId;
  });
  on("rivet-selected", () => {
    reviews.selected = null; // the keys review no finding while a rivet is shown
  });
  on("finding-shown", ({ finding }) => {
    remember(reviews, finding);
    if (document.activeElement !== notes) notes.value = finding.notes || "";
    for (const button of document.querySelectorAll("#review-dispositions button")) {
      button.classList.toggle("chosen", button.dataset.disposition === (finding.disposition ?? ""));
    }
    for (const button of document.querySelectorAll("#review-severities button")) {
      button.classList.toggle("chosen", button.dataset.severity === (finding.severity ?? ""));
    }
  });
}

function choice(key, label, dataset, onClick) {
  const button = el("button", { type: "button", class: "choice", dataset }, el("kbd", {}, key), ` ${label}`);
  button.addEventListener("click", onClick);
  return button;
}

// Keeps the newest version seen of each finding: a slow load must not hand a later change a stale version.
function remember(reviews, finding) {
  const known = reviews.known.get(finding.id);
  if (!known || known.version <= finding.version) reviews.known.set(finding.id, finding);
}

// The review fields `changes` would really change on `finding`, with the values they have now.
function replaced(finding, changes) {
  const now = (name) => finding[name] ?? null;
  const wanted = (name) => (name === "notes" ? changes.notes.trim() || null : changes[name]);
  return Object.fromEntries(
    Object.keys(changes).filter((name) => now(name) !== wanted(name)).map((name) => [name, now(name)]),
  );
}

async function saveReview(reviews, id, changes, { undoable }) {
  const finding = reviews.known.get(id) ?? (await api(`/api/findings/${id}`));
  remember(reviews, finding);
  const before = replaced(finding, changes);
  if (!Object.keys(before).length) return;
  try {
    const updated = await api(`/api/findings/${id}/review`, {
      method: "PATCH",
      body: { version: finding.version, ...changes },
    });
    remember(reviews, updated);
    if (undoable) reviews.undo.push({ id, before });
    const saved = undoable ? `Saved F${id} (version ${updated.version}); u undoes it.` : `Undone on F${id}`;
    reviewMessage(undoable ? saved : `${saved} (version ${updated.version}).`, "ok");
    emit("finding-changed", { finding: updated });
  } catch (error) {
    reviewMessage(error.message, "error");
    if (error.status !== 409) return;
    const fresh = await api(`/api/findings/${id}`);
    reviews.known.set(id, fresh);
    emit("finding-changed", { finding: fresh });
  }
}
