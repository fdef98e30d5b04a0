"""Localization options of ingest: locator, its parameters, pose clock offset and a structure model."""
