"""The VOAR error tree.

Every error a user can cause is a ``VoarError`` whose message is one plain sentence: what is
wrong, the offending value, and how to mend it.  Each subclass also inherits the built-in
exception it means, so callers that only know Python's own hierarchy still catch it.
"""

from __future__ import annotations


class VoarError(Exception):
    """Root of every error VOAR raises on bad input or an impossible request."""


class ConfigError(VoarError, ValueError):
    """A job spec or an override is malformed or names an unknown key."""


class SiteError(VoarError, ValueError):
    """An area of interest or a terrain model cannot be used as given."""


class SiteFileError(SiteError, OSError):
    """A site input file is missing or unreadable."""


class CameraError(VoarError, ValueError):
    """A camera is unknown or its parameters are physically impossible."""


class InfeasibleMission(VoarError, ValueError):
    """No flight satisfies the battery, waypoint or clearance limits."""


class StoreError(VoarError, OSError):
    """The run store cannot be read or written."""


class BackendUnavailable(VoarError, RuntimeError):
    """The requested execution backend cannot be started here."""


class IslandFailed(VoarError, RuntimeError):
    """An optimiser island raised; the original error is chained."""


class MissionError(VoarError, ValueError):
    """A mission file cannot express what was asked (format, autopilot, frame, gimbal limits)."""


class UploadError(VoarError, ConnectionError):
    """A vehicle did not answer, or refused a mission, over MAVLink."""


class PrivacyError(VoarError, ValueError):
    """Private zones or regions of interest cannot be used as given, or forbid mode cannot be met."""


class ClusterUnreachable(BackendUnavailable, ConnectionError):
    """No Ray cluster (its dashboard, which serves the Jobs API) answers at the address given."""


class UnknownJob(VoarError, LookupError):
    """The cluster has no job with the id given."""


class SweepError(ConfigError):
    """A sweep file is malformed, or one of the runs it describes is not a valid job."""


class SimulateError(VoarError, ValueError):
    """A run cannot be simulated as asked (missing optional pieces, nothing to reconstruct, bad profile)."""
