"""Image enhancement filters (IIW section V.B). Importing this package registers every built-in filter."""
from pipelines.enhance import monoscopic, stereoscopic  # noqa: F401
