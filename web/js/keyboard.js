// Single-key shortcuts. Each part registers its own keys; none fires while the inspector types in a field, and a
// focused slider keeps its arrow keys (the slider itself moves one step; nothing else moves with it). A key held
// with Ctrl (or ⌘) is registered as "Ctrl+<key>", so Ctrl+C stays what it is unless a part asks for it.

const handlers = new Map();
const SLIDER_KEYS = new Set(["ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown", "Home", "End", "PageUp", "PageDown"]);

export function onKey(keys, handler) {
  for (const key of keys) handlers.set(key, handler);
}

document.addEventListener("keydown", (event) => {
  const target = event.target;
  if (target.matches("input[type=text], input[type=number], select, textarea")) return;
  if (target.matches("input[type=range]") && SLIDER_KEYS.has(event.key)) return;
  if (event.altKey) return;
  const handler = handlers.get(event.ctrlKey || event.metaKey ? `Ctrl+${event.key.toLowerCase()}` : event.key);
  if (handler) handler(event);
});
