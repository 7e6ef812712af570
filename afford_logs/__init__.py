"""afford-logs: offline log replay and dataset tooling over MCAP for 3D affordance detection."""

from __future__ import annotations

from afford_logs.errors import (
    AffordLogsError,
    CheckpointError,
    ConfigError,
    DatasetError,
    LabelError,
    LayoutError,
    OutputError,
    RecordingError,
)
from afford_logs.labels import AFFORDANCES, HELD_OUT, SYNONYMS
from afford_logs.types import (
    DepthFrame,
    FramePrediction,
    GroundTruth,
    Intrinsics,
    ObjectCrop,
    ObjectPrediction,
    Prediction,
)

__version__ = "0.1.0"

__all__ = [
    "AFFORDANCES",
    "HELD_OUT",
    "SYNONYMS",
    "AffordLogsError",
    "CheckpointError",
    "ConfigError",
    "DatasetError",
    "DepthFrame",
    "FramePrediction",
    "GroundTruth",
    "Intrinsics",
    "LabelError",
    "LayoutError",
    "ObjectCrop",
    "ObjectPrediction",
    "OutputError",
    "Prediction",
    "RecordingError",
    "__version__",
]
