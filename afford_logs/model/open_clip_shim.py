"""The one place afford-logs uses a private open_clip API: building CLIP's text tower alone.

open_clip has no public call that builds only the text half of a CLIP model from a config;
``open_clip.model._build_text_tower`` is what ``open_clip.model.CLIP`` itself calls. Building
it here keeps the CLIP text encoder from allocating a vision tower it never uses. When an
open_clip release renames or changes that function, :func:`build_text_tower` fails with one
clear error, and ``tests/model/test_open_clip_shim.py`` fails on the new release before any
user does (it checks the signature and that the tower computes what ``CLIP.encode_text`` does).
Known to work: open-clip-torch 2.24 to 4.3.
"""

from __future__ import annotations

import inspect

from torch import nn

from afford_logs.errors import CheckpointError

PRIVATE_API = "open_clip.model._build_text_tower(embed_dim, text_cfg, quick_gelu=...)"
"""What this module relies on."""


def build_text_tower(*, embed_dim: int, quick_gelu: bool, **sizes: int) -> nn.Module:
    """Return an untrained CLIP text tower (token ids (L, context_length) -> (L, embed_dim)).

    ``sizes`` are ``open_clip.model.CLIPTextCfg`` fields (``context_length``, ``vocab_size``,
    ``width``, ``heads``, ``layers``), those of the checkpoint the tower will load;
    ``quick_gelu`` for OpenAI's original weights. :class:`CheckpointError` when the installed
    open_clip lacks the API.
    """
    import open_clip
    from open_clip import model

    build = getattr(model, "_build_text_tower", None)
    config = getattr(model, "CLIPTextCfg", None)
    params = list(inspect.signature(build).parameters) if callable(build) else []
    if (
        not callable(build)
        or config is None
        or params[:3] != ["embed_dim", "text_cfg", "quick_gelu"]
    ):
        raise CheckpointError(
            f"open_clip {open_clip.__version__} has no {PRIVATE_API}, which the clip text "
            "encoder builds on: install open-clip-torch 2.24 to 4.3"
        )
    tower: nn.Module = build(embed_dim, config(**sizes), quick_gelu=quick_gelu)
    return tower
