"""Where a processing run's frames are processed: in this process (default) or fanned out to a Dask cluster."""
