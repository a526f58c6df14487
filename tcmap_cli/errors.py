"""The exception hierarchy: one root, one subclass per subsystem.

Library code raises these with a message that names the file (or topic, robot, …) and the
problem; the CLI turns them into a one-line message once (``tcmap_cli.cli.main``).
``exit_code`` is what the CLI exits with: 2 for bad input or usage, 1 for a runtime failure.
"""

from __future__ import annotations


class TcmapError(Exception):
    """Root of every error tcmap raises on purpose."""

    exit_code: int = 2


class InputError(TcmapError):
    """Bad input given by the user (a value, a path, an option combination)."""


class OutputError(InputError):
    """An output cannot be claimed or written: in use, not empty, an input, not writable."""


class MeshError(TcmapError):
    """A mesh is invalid (NaN vertices, out-of-range faces, empty) or cannot be read/written."""


class RecordingError(TcmapError):
    """A recording cannot be read, has no usable streams, or a message cannot be decoded."""


class PerceptionError(TcmapError):
    """Segmentation or meshing failed for a frame (the caller may skip the frame)."""


class ObjectChoiceError(PerceptionError):
    """The object colour (automatic or given) gives a background-like mask, or none is visible.

    The message lists the candidate colours to try with ``--color``; ``--force`` goes on.
    """


class FrameSkipped(PerceptionError):  # noqa: N818  (it is a signal, not a failure)
    """A frame has no usable mesh; ``reason`` says why. Callers skip it and go on."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class SpectralError(TcmapError):
    """The Laplacian eigenproblem cannot be set up or solved for a mesh."""


class MappingError(TcmapError):
    """The functional/point map cannot be computed (e.g. a frame too small for I_max)."""


class SimulationError(TcmapError):
    """The simulator (ARAP model, renderer, scenario file) got bad input or failed."""


class ConfigError(TcmapError):
    """A configuration file (robots yaml, scenario yaml) is missing, malformed or unsafe."""


class ControlError(TcmapError):
    """The control loop refused a command or stopped on a fault."""

    exit_code = 1


class RobotLinkError(ControlError):
    """The TCP link to a robot failed: time-out, dropped connection, bad or stale reply."""


__all__ = [
    "ConfigError",
    "ControlError",
    "FrameSkipped",
    "InputError",
    "MappingError",
    "MeshError",
    "ObjectChoiceError",
    "OutputError",
    "PerceptionError",
    "RecordingError",
    "RobotLinkError",
    "SimulationError",
    "SpectralError",
    "TcmapError",
]
