"""Domain errors raised by the pipelines; the server and CLI map them to messages once, at the edge."""

from __future__ import annotations

from pathlib import Path


class PipelineError(Exception):
    """Base of every error the pipelines raise on purpose."""


class RecordingError(PipelineError):
    """A recording cannot be read: names the file and what is wrong with it."""

    def __init__(self, path: str | Path, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self):
        # Raised in an ingest's worker process, it must unpickle in the coordinator with both its arguments.
        return (type(self), (self.path, self.problem))


class ParameterError(PipelineError):
    """Parameters given to a registered filter or detector do not validate."""


class UnknownPipelineError(PipelineError):
    """No filter or detector is registered under the requested name."""
