"""Processing runs: a flight processed (at ingest, or again later) with a filter chain, a detector and fusion."""
