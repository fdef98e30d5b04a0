"""The IIW web service: database, API, CLI and the 3D scene."""
