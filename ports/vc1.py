"""VC-1 (Majumdar et al. 2023) frame encoder weights -> the Flax ViT of ``a2a_jax.models.idm``.

VC-1 base is a MAE-pretrained ViT-B/16 (timm layout); its checkpoint ``vc1_vitb.pth`` holds
``{"model": state_dict}`` (a bare state dict works too). Point ``IDMConfig.vc1_path`` at the
folder holding it. Keys may carry ``module.`` / ``encoder.`` prefixes; MAE decoder keys,
``mask_token`` and classifier ``head.*`` are ignored. torch is imported lazily, one thread.
"""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from a2a_jax.errors import MissingFileError

CHECKPOINT_FILE = "vc1_vitb.pth"
_IGNORED = ("decoder", "mask_token", "head.", "fc_norm")


def read_state_dict(folder: str | pathlib.Path) -> dict[str, np.ndarray]:
    """The encoder's tensors of ``folder/vc1_vitb.pth`` as float32 numpy arrays, prefixes stripped."""
    path = pathlib.Path(folder) / CHECKPOINT_FILE
    if not path.is_file():
        raise MissingFileError(f"no VC-1 checkpoint at {str(path)!r} (expected {CHECKPOINT_FILE} in {str(folder)!r})")
    import torch

    raw = torch.load(path, map_location="cpu", weights_only=True)
    raw = raw.get("model", raw) if isinstance(raw, dict) else raw
    out = {}
    for key, value in raw.items():
        for prefix in ("module.", "encoder."):
            key = key[len(prefix):] if key.startswith(prefix) else key
        if not key.startswith(_IGNORED):
            out[key] = value.detach().float().numpy()
    return out


def vit_params(state: dict[str, np.ndarray], depth: int) -> dict[str, Any]:
    """timm ViT state dict -> ``ViTEncoder`` params (Dense kernels transposed, conv to HWIO)."""
    missing = [k for k in ("cls_token", "pos_embed", "patch_embed.proj.weight", "norm.weight")
               + tuple(f"blocks.{i}.attn.qkv.weight" for i in range(depth)) if k not in state]
    if missing:
        raise KeyError(f"VC-1 state dict lacks {missing[:4]}{'...' if len(missing) > 4 else ''}; "
                       f"it holds e.g. {sorted(state)[:6]}")
    dense = lambda p: {"kernel": state[f"{p}.weight"].T, "bias": state[f"{p}.bias"]}
    norm = lambda p: {"scale": state[f"{p}.weight"], "bias": state[f"{p}.bias"]}
    params = {
        "cls_token": state["cls_token"],
        "pos_embed": state["pos_embed"],
        "patch_embed": {"kernel": state["patch_embed.proj.weight"].transpose(2, 3, 1, 0),
                        "bias": state["patch_embed.proj.bias"]},
        "norm": norm("norm"),
    }
    for i in range(depth):
        b = f"blocks.{i}"
        params[f"block_{i}"] = {"norm1": norm(f"{b}.norm1"), "qkv": dense(f"{b}.attn.qkv"),
                                "proj": dense(f"{b}.attn.proj"), "norm2": norm(f"{b}.norm2"),
                                "fc1": dense(f"{b}.mlp.fc1"), "fc2": dense(f"{b}.mlp.fc2")}
    return params


def load_vc1(folder: str | pathlib.Path, depth: int) -> dict[str, Any]:
    """``ViTEncoder`` params (numpy) of the VC-1 checkpoint in ``folder``, ``depth`` blocks
    converted (their shapes are checked against the model by ``a2a_jax.models.idm``)."""
    return vit_params(read_state_dict(folder), depth)
