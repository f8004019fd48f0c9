# SAC on CTROCT3D-Coords-v1, the 3-D task (docs/3d.md) (rl-baselines3-zoo format).
# ctr-oct train --algo sac --env CTROCT3D-Coords-v1
# 4 in-process envs; train_freq 1 x 4 envs = 4 transitions per gradient step, the 2-D
# config's update-to-data ratio (1 gradient step per 4 transitions). BenchTimeCost charges each
# step its bench time (1 per s, training only): the evaluation counts bench time beside iterations.
CTROCT3D-Coords-v1:
  n_envs: 4
  n_timesteps: 40000
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  env_wrapper: ctr_oct_env.agents.wrappers.BenchTimeCost
  learning_rate: !!float 1e-3
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
  tau: 0.02
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: {net_arch: [64, 64]}
ctr_oct:
  seed: 0
  eval_freq: 10000
  eval_episodes: 30
  checkpoint_freq: 10000
  vec_env: dummy
