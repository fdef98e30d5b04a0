"""Recording sources beyond folders: the CLI options that describe them and duplicate-ingest detection."""
