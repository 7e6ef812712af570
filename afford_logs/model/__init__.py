"""The affordance model (torch only): text encoders, PointNet++ backbones, heads, distillation.

Public entry points: :func:`load_predictor` / :class:`Predictor` (inference),
:func:`get_text_encoder`, :class:`AffordanceNet` / :class:`ModelConfig` (training).
"""

from afford_logs.model.network import AffordanceNet, ModelConfig
from afford_logs.model.predictor import Predictor, default_checkpoint_path, load_predictor
from afford_logs.model.text import TextEncoder, get_text_encoder

__all__ = [
    "AffordanceNet",
    "ModelConfig",
    "Predictor",
    "TextEncoder",
    "default_checkpoint_path",
    "get_text_encoder",
    "load_predictor",
]
