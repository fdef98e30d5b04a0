"""The IIW surface crack detector of Siegel and Gunatilake (1997), section V.C; importing it registers 'iiw'."""

from iiw.pipelines.detect.iiw import detector  # noqa: F401
