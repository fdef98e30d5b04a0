"""Recording uploads: POST an archive of a recording; it is checked, unpacked into a staging folder and ingested."""
