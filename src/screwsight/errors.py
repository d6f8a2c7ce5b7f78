"""Exceptions of screwsight.

Every error that bad input can cause is a :class:`ScrewsightError` whose message
is one line naming the culprit (file, line, frame or field). The CLI prints
that line and exits with code 2.
"""

from __future__ import annotations

__all__ = [
    "ScrewsightError",
    "CalibrationError",
    "RecordingError",
    "ImageError",
    "TransformError",
    "OutputError",
]


class ScrewsightError(Exception):
    """Base class: bad input, reported as one line, CLI exit code 2."""


class CalibrationError(ScrewsightError):
    """A calibration file is missing, malformed or inconsistent."""


class RecordingError(ScrewsightError):
    """A recording folder, its frames.jsonl or ground_truth.json is malformed."""


class ImageError(ScrewsightError):
    """An image is missing, corrupt, or of the wrong size."""


class TransformError(ScrewsightError):
    """A homogeneous transform is not a rigid 4x4 matrix."""


class OutputError(ScrewsightError):
    """An output file or folder cannot be written (no such folder, a file in the way, no permission, disk full)."""
