"""The affordance model: text encoders, point backbones, heads, distillation (torch), and the
student's inference in numpy (:mod:`afford_logs.model.numpy_student`).

Public entry points: :func:`load_predictor` / :class:`Predictor` (inference on torch),
:func:`load_inference_predictor` (the numpy student where it runs the checkpoint, else torch),
:func:`get_text_encoder`, :class:`AffordanceNet` / :class:`ModelConfig` (training). They are
loaded on first use: importing a torch-free submodule (``runtime``, ``numpy_student``,
``torch_file``) does not import torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "AffordanceNet": "afford_logs.model.network",
    "ModelConfig": "afford_logs.model.network",
    "Predictor": "afford_logs.model.predictor",
    "default_checkpoint_path": "afford_logs.model.runtime",
    "load_inference_predictor": "afford_logs.model.runtime",
    "load_predictor": "afford_logs.model.predictor",
    "TextEncoder": "afford_logs.model.text",
    "get_text_encoder": "afford_logs.model.text",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
