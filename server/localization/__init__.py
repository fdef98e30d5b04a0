"""Localization options of ingest (issue 6): locator, its parameters, pose clock offset and a structure model."""
