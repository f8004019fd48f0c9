# The 3-D pixel agent on CTROCT3D-Image-v2 (docs/3d.md): SB3's SAC CnnPolicy with the small
# CoordConv encoder of the 2-D pixel agent (SmallCNN), trained by DAgger (agents/distill.py)
# from the shipped 3-D coordinate agent (sac3d, the teacher) under domain randomization (the
# "randomized" preset), before any RL step: n_timesteps 0 (a CNN SAC from pixels costs ~0.4 s
# per gradient step on this machine). The teacher reads the tracker's coordinates; the trained
# agent reads pixels only.
# ctr-oct train --algo sac --env CTROCT3D-Image-v2
CTROCT3D-Image-v2:
  n_envs: 1
  n_timesteps: 0
  policy: CnnPolicy
  normalize: false
  env_kwargs: {config: randomized}
  buffer_size: 1000
  learning_starts: 1000
  batch_size: 128
  gamma: 0.95
  policy_kwargs:
    features_extractor_class: ctr_oct_env.agents.policies.SmallCNN
    features_extractor_kwargs: {features_dim: 64, channels: 8}
    net_arch: [64, 64]
    normalize_images: true
ctr_oct:
  seed: 0
  distill: {teacher: sac3d, rounds: 5, samples: 6000, epochs: 10, lr: 0.001, batch_size: 128}
  eval_freq: 10000
  eval_episodes: 30
  checkpoint_freq: 10000
  vec_env: dummy
