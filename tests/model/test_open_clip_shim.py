"""The open_clip private API behind model/open_clip_shim.py: fails here first when open_clip
changes (renamed function, new signature, a tower that computes something else)."""

from __future__ import annotations

import inspect

import pytest
import torch

from afford_logs.errors import CheckpointError
from afford_logs.model.open_clip_shim import build_text_tower


def test_private_build_text_tower_keeps_its_signature() -> None:
    from open_clip import model

    params = list(inspect.signature(model._build_text_tower).parameters)
    assert params[:3] == ["embed_dim", "text_cfg", "quick_gelu"], params
    fields = set(model.CLIPTextCfg.__dataclass_fields__)
    assert {"context_length", "vocab_size", "width", "heads", "layers"} <= fields


@pytest.mark.parametrize("quick_gelu", [False, True])
def test_shim_tower_is_clip_encode_text(quick_gelu: bool) -> None:
    import open_clip
    from open_clip.model import CLIP, CLIPTextCfg, CLIPVisionCfg

    torch.manual_seed(0)
    clip = CLIP(
        embed_dim=48,
        vision_cfg=CLIPVisionCfg(layers=1, width=32, patch_size=16, image_size=32, head_width=32),
        text_cfg=CLIPTextCfg(width=64, heads=1, layers=2),
        quick_gelu=quick_gelu,
    ).eval()
    sizes = {"context_length": 77, "vocab_size": 49408, "width": 64, "heads": 1, "layers": 2}
    tower = build_text_tower(embed_dim=48, quick_gelu=quick_gelu, **sizes).eval()
    clip_text = {k: v for k, v in clip.state_dict().items() if k in tower.state_dict()}
    assert set(tower.state_dict()) - set(clip_text) <= {"attn_mask"}
    tower.load_state_dict(clip_text, strict=False)
    tokens = open_clip.get_tokenizer("ViT-B-32")(["grasp", "take a seat", "wrap_grasp"])
    with torch.no_grad():
        assert torch.allclose(tower(tokens), clip.encode_text(tokens), atol=1e-5)


def test_shim_says_which_open_clip_it_needs(monkeypatch: pytest.MonkeyPatch) -> None:
    from open_clip import model

    monkeypatch.delattr(model, "_build_text_tower")  # as a release without it would
    with pytest.raises(CheckpointError, match="install open-clip-torch 2.24 to 4.3"):
        build_text_tower(embed_dim=8, quick_gelu=False, width=8, heads=1, layers=1)
