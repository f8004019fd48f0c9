"""Supervised pretraining of the pixel agent's encoder on simulator ground truth.

Before RL, ``ctr-oct train`` (config key ``ctr_oct.pretrain``) rolls the training envs with
random actions, labels every observation with the true tip and the target (normalized image
coordinates, and the tip relative to the target in the fine view's pixels), and fits the
policy's feature extractor (:mod:`agents.policies`) to those labels through a linear probe, so
RL starts from features that already encode where the tip and the target are. The labels are
used in training only: the trained agent sees pixels.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

FINE_CLIP = 1.5  # tip - target in fine-view half-widths, clipped (beyond: far from the target)


def collect(venv: Any, samples: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``samples`` observations from random actions, with (tip, target, fine offset) labels."""
    rng = np.random.default_rng(seed)
    width, height = venv.get_attr("width_px")[0], venv.get_attr("height_px")[0]
    crop = venv.get_attr("config")[0].image_size_px
    size = np.array([width, height], dtype=np.float64)
    obs_list, labels = [], []
    obs = venv.reset()
    infos = list(venv.reset_infos)
    while len(obs_list) < samples:
        for o, info in zip(obs, infos, strict=True):
            tip, target = np.asarray(info["tip_px"]), np.asarray(info["target_px"])
            fine = np.clip((tip - np.round(target)) / (crop / 2), -FINE_CLIP, FINE_CLIP)
            labels.append(np.concatenate([2 * tip / size - 1, 2 * target / size - 1, fine]))
            obs_list.append(o)
        actions = rng.uniform(-1, 1, size=(venv.num_envs, 2)).astype(np.float32)
        obs, _, dones, step_infos = venv.step(actions)
        # after an auto-reset, obs is the new episode's first one: label it from reset_infos
        infos = [venv.reset_infos[i] if d else step_infos[i] for i, d in enumerate(dones)]
    return np.stack(obs_list[:samples]), np.stack(labels[:samples]).astype(np.float32)


def pretrain_encoder(
    model: Any, venv: Any, samples: int = 20_000, epochs: int = 5, lr: float = 1e-3, seed: int = 0
) -> dict[str, float]:
    """Fit ``model.policy.features_extractor`` to ground-truth positions via a linear probe."""
    import torch
    from torch import nn

    t0 = time.perf_counter()
    obs, labels = collect(venv, samples, seed)
    collect_s = time.perf_counter() - t0
    encoder = model.policy.features_extractor
    probe = nn.Linear(encoder.features_dim, labels.shape[1])
    params = [*encoder.parameters(), *probe.parameters()]
    optimizer = torch.optim.Adam(params, lr=lr)
    gen = torch.Generator().manual_seed(seed)
    x_all = torch.as_tensor(obs)
    y_all = torch.as_tensor(labels)
    n_val = max(len(x_all) // 10, 1)
    x_val, y_val, x_tr, y_tr = x_all[:n_val], y_all[:n_val], x_all[n_val:], y_all[n_val:]
    for _ in range(epochs):
        order = torch.randperm(len(x_tr), generator=gen)
        for batch in order.split(64):
            pred = probe(encoder(x_tr[batch].float() / 255.0))
            loss = nn.functional.mse_loss(pred, y_tr[batch])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    with torch.no_grad():
        err = probe(encoder(x_val.float() / 255.0)) - y_val
    return {
        "samples": float(samples),
        "epochs": float(epochs),
        "collect_s": round(collect_s, 1),
        "wall_s": round(time.perf_counter() - t0, 1),
        "val_rmse_tip": float(err[:, :2].pow(2).mean().sqrt()),
        "val_rmse_target": float(err[:, 2:4].pow(2).mean().sqrt()),
        "val_rmse_fine": float(err[:, 4:].pow(2).mean().sqrt()),
    }
