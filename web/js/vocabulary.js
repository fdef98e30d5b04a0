// The review vocabulary (/api/review-vocabulary): dispositions with their labels and keys, severities, statuses.

import { api } from "./api.js";

// Keys 1-7 give the dispositions in the vocabulary's order; a, s, d the severities.
export const DISPOSITION_KEYS = "1234567";
export const SEVERITY_KEYS = { a: "minor", s: "major", d: "critical" };

export async function loadVocabulary() {
  const vocabulary = await api("/api/review-vocabulary");
  const labels = new Map(vocabulary.dispositions.map((d) => [d.name, d.label]));
  return { ...vocabulary, label: (name) => labels.get(name) ?? "–" };
}
