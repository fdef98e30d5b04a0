// The IIW console's pages as ES modules (no build step): this entry runs the page named by <body data-page>;
// the parts live in /static/js/, one idea each, and talk through DOM events (js/events.js).

import { showError } from "./js/dom.js";
import { flightListPage } from "./js/flight-list.js";
import { flightPage } from "./js/flight-page.js";
import { loginPage } from "./js/login.js";

const PAGES = { login: loginPage, flights: flightListPage, flight: flightPage };

// Module scripts run after the document is parsed, so the page's elements are all there.
Promise.resolve()
  .then(() => PAGES[document.body.dataset.page]())
  .catch((error) => {
    if (error.status !== 401) showError(error);
  });
