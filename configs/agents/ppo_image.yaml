# PPO from pixels on CTROCT-Image-v1, task "xy" (rl-baselines3-zoo format): the earlier pixel
# agent's recipe, not shipped since the DAgger one (sac_image.yaml, docs/agents.md) lands at
# ξ = 10 µm. Trained under domain randomization (the "randomized" preset: robot, stages, probe,
# sample preset and the image's appearance, issue 11), so that it transfers across samples and
# instruments.
# A small CoordConv CNN (SmallCNNPolicy = CnnPolicy with ctr_oct_env.agents.policies.SmallCNN)
# keeps the zip under 1 MB; ctr-oct train first fits its convolutions to the true tip and target
# positions (ctr_oct.pretrain, ground truth in training only), then PPO trains end to end.
# ctr-oct train --algo ppo --env CTROCT-Image-v1
# rl-zoo3 reads the env block as is: python -m rl_zoo3.train --algo ppo --env CTROCT-Image-v1 \
#   --gym-packages ctr_oct_env -conf <this file> --seed 0 --eval-freq 20000 --eval-episodes 30
# rl-zoo3 has no encoder pretraining: under it this agent trains from a random encoder. The
# ctr_oct block (ignored by rl-zoo3) holds that pretraining, the seed and cadences.
CTROCT-Image-v1:
  n_envs: 2
  n_timesteps: !!float 3e5
  policy: ctr_oct_env.agents.policies.SmallCNNPolicy
  normalize: "{'norm_obs': False, 'norm_reward': True}"
  env_kwargs: {task: xy, config: randomized}
  env_wrapper: ctr_oct_env.agents.wrappers.TrueSuccessBonus
  n_steps: 512
  batch_size: 128
  n_epochs: 4
  gamma: 0.97
  gae_lambda: 0.95
  learning_rate: !!float 5e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    features_extractor_kwargs: {features_dim: 64, channels: 8}
    net_arch: [64]
    log_std_init: -1.0
    normalize_images: true
ctr_oct:
  seed: 0
  pretrain: {samples: 20000, epochs: 10, lr: 0.001}
  eval_freq: 20000
  eval_episodes: 30
  checkpoint_freq: 50000
  vec_env: subproc  # pretraining labels observations from the per-env reset infos
