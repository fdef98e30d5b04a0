"""The catalogue of registered filters and detectors, as the API serves it."""
