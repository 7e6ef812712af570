"""Errors raised by afford-logs; only ``cli/`` turns them into exit codes."""

from __future__ import annotations


class AffordLogsError(Exception):
    """Root of every error afford-logs raises on bad input or bad state."""


class RecordingError(AffordLogsError):
    """A recording cannot be read: truncated, not a recording, missing streams."""


class LayoutError(RecordingError):
    """The topic layout of a recording is not one afford-logs knows, or is incomplete."""


class OutputError(AffordLogsError):
    """An output cannot be written: exists without --force, equals the input, bad path."""


class CheckpointError(AffordLogsError):
    """A model checkpoint is missing, corrupt, or not an afford-logs checkpoint."""


class DatasetError(AffordLogsError):
    """A dataset file is missing or does not follow the OpenAD pkl schema."""


class LabelError(AffordLogsError):
    """A label list is empty or malformed."""


class ConfigError(AffordLogsError):
    """Command options that do not go together, or an option value out of its range."""
