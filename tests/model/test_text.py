"""Text encoders: the bundled MiniLM and CLIP's text tower from a saved (random) checkpoint."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from afford_logs.errors import CheckpointError, ConfigError
from afford_logs.model.text import get_text_encoder


def test_minilm_encodes_normalised_384d_and_is_cached() -> None:
    enc = get_text_encoder("minilm")
    emb = enc.encode(["grasp", "grab", "slice", "take a seat"])
    assert enc.dim == 384 and emb.shape == (4, 384) and emb.dtype == torch.float32
    assert torch.allclose(emb.norm(dim=1), torch.ones(4), atol=1e-5)
    assert get_text_encoder("minilm") is enc
    # the real model knows that "grab" is closer to "grasp" than "slice" is
    assert float(emb[0] @ emb[1]) > float(emb[0] @ emb[2])


def _tiny_clip(path: Path) -> torch.nn.Module:
    from open_clip.model import CLIP, CLIPTextCfg, CLIPVisionCfg

    torch.manual_seed(0)
    model = CLIP(
        embed_dim=48,
        vision_cfg=CLIPVisionCfg(layers=1, width=32, patch_size=16, image_size=32, head_width=32),
        text_cfg=CLIPTextCfg(width=64, heads=1, layers=2),
    ).eval()
    torch.save(model.state_dict(), path)
    return model


def test_clip_loads_saved_random_checkpoint_and_matches_encode_text(tmp_path: Path) -> None:
    import open_clip

    ckpt = tmp_path / "tiny_clip.pt"
    model = _tiny_clip(ckpt)
    enc = get_text_encoder("clip", checkpoint=ckpt)
    labels = ["grasp", "take a seat", "wrap_grasp"]
    emb = enc.encode(labels)
    assert enc.dim == 48 and emb.shape == (3, 48)
    with torch.no_grad():
        ref = model.encode_text(open_clip.get_tokenizer("ViT-B-32")(labels), normalize=True)
    assert torch.allclose(emb, ref, atol=1e-5)


def test_clip_needs_a_real_checkpoint(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="--clip-checkpoint"):
        get_text_encoder("clip")
    bad = tmp_path / "not_clip.pt"
    torch.save({"weight": torch.zeros(3)}, bad)
    with pytest.raises(CheckpointError, match="not a CLIP checkpoint"):
        get_text_encoder("clip", checkpoint=bad)
    junk = tmp_path / "junk.pt"
    junk.write_text("hello")
    with pytest.raises(CheckpointError):
        get_text_encoder("clip", checkpoint=junk)
    with pytest.raises(ConfigError, match="unknown text encoder"):
        get_text_encoder("bert")
