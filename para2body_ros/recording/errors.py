"""Exceptions raised by the recording layer."""

from para2body_ros.errors import Para2BodyError


class RecordingError(Para2BodyError):
    """A run log cannot be created, written, read or recovered; the message says which and why."""
