"""Image enhancement filters (IIW section V.B). Importing this package registers every built-in filter."""

from iiw.pipelines.enhance import monoscopic, stereoscopic  # noqa: F401
