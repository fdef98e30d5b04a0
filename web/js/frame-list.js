// A flight's stored frames, however many there are: the timeline's summary at once (how many, the runs of
// recording indices, the detections per stretch of frames) and each frame's own record (its timestamp) a page at a
// time, when the viewer reaches it. A 10,000-frame flight so costs the console one small answer, not 10,000 records.
//
// A frame's place ("position") is its 0-based rank among the flight's stored frames; its recording index may skip
// (a live session's dropped frames).

import { api } from "./api.js";

const PAGE = 200; // frame records a request asks for

// `ticks`: the most the timeline is to show, one per frame up to that many frames, one per stretch beyond.
export async function loadFrameList(flight, { ticks }) {
  const bins = Math.max(1, Math.floor(ticks));
  return new FrameList(flight, await api(`/api/flights/${flight.id}/frames/timeline?bins=${bins}`));
}

// The last place i in the ascending `starts` with starts[i] <= value (0 when none is).
function lastAtMost(starts, value) {
  let low = 0;
  let high = starts.length - 1;
  while (low < high) {
    const middle = Math.ceil((low + high) / 2);
    if (starts[middle] <= value) low = middle;
    else high = middle - 1;
  }
  return low;
}

class FrameList {
  constructor(flight, timeline) {
    this.flight = flight;
    this.count = timeline.count;
    this.bins = timeline.bins; // [{first, last, detections, peak}] by position, in order
    this.firstTimestamp = timeline.first_timestamp;
    this.ranges = timeline.index_ranges; // [[first, last]] recording indices, inclusive
    this.rangeStarts = []; // the position of each range's first frame
    let before = 0;
    for (const [first, last] of this.ranges) {
      this.rangeStarts.push(before);
      before += last - first + 1;
    }
    this.rangeFirsts = this.ranges.map(([first]) => first);
    this.binFirsts = this.bins.map((b) => b.first);
    this.pages = new Map(); // page number -> promise of its records
  }

  // The recording index of the frame at `position`.
  indexAt(position) {
    const range = lastAtMost(this.rangeStarts, position);
    return this.ranges[range][0] + position - this.rangeStarts[range];
  }

  // The position of the frame with recording index `index`; -1 when the flight has none.
  positionOf(index) {
    if (!this.count) return -1;
    const range = lastAtMost(this.rangeFirsts, index);
    const [first, last] = this.ranges[range];
    return index >= first && index <= last ? this.rangeStarts[range] + index - first : -1;
  }

  // The timeline bin that holds the frame at `position`.
  binOf(position) {
    return lastAtMost(this.binFirsts, position);
  }

  // The frame's record ({index, timestamp, position, detection_count}), fetched with its page on first need.
  async record(position) {
    const page = Math.floor(position / PAGE);
    if (!this.pages.has(page)) {
      const asked = api(`/api/flights/${this.flight.id}/frames?limit=${PAGE}&offset=${page * PAGE}`);
      asked.catch(() => this.pages.delete(page)); // a failed page is asked for again next time
      this.pages.set(page, asked);
    }
    return (await this.pages.get(page))[position - page * PAGE];
  }
}
