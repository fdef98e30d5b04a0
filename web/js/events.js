// The parts of a page talk through CustomEvents on `document`; each event is documented at the top of the module
// that emits it.

export function emit(name, detail) {
  document.dispatchEvent(new CustomEvent(name, { detail }));
}

// Calls `handler(detail)` for every `name` event.
export function on(name, handler) {
  document.addEventListener(name, (event) => handler(event.detail));
}
