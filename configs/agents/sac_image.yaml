# The pixel agent on CTROCT-Image-v1, task "xy", at ξ = 10 µm (the paper's accuracy): SB3's SAC
# CnnPolicy with the small CoordConv encoder (SmallCNN), trained by DAgger (agents/distill.py)
# from the shipped coordinate agent with its Jacobian finisher (finish, the teacher, built on
# this config so that it finishes at this ξ) under domain randomization (the "randomized"
# preset's ranges: randomization enabled with its defaults), before any RL step: n_timesteps 0.
# The teacher reads the tracker's coordinates; the trained agent reads pixels only.
# ctr-oct train --algo sac --env CTROCT-Image-v1
CTROCT-Image-v1:
  n_envs: 1
  n_timesteps: 0
  policy: CnnPolicy
  normalize: false
  env_kwargs: {task: xy, config: {randomization: {enabled: true}, task: {tolerance_um: 10.0}}}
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
  distill: {teacher: finish, rounds: 5, samples: 6000, epochs: 10, lr: 0.001, batch_size: 128}
  eval_freq: 10000
  eval_episodes: 30
  checkpoint_freq: 10000
  vec_env: dummy
