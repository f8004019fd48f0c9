CTROCT3D-Coords-v0:
  batch_size: 256
  buffer_size: 100000
  env_kwargs: {}
  env_wrapper: ctr_oct_env.agents.wrappers.BenchTimeCost
  gamma: 0.95
  gradient_steps: 1
  learning_rate: 0.001
  learning_starts: 1000
  n_envs: 4
  n_timesteps: 40000
  normalize: '{''norm_obs'': True, ''norm_reward'': False}'
  policy: MlpPolicy
  policy_kwargs:
    net_arch:
    - 64
    - 64
  tau: 0.02
  train_freq: 1
ctr_oct:
  algo: sac
  checkpoint_freq: 10000
  eval_episodes: 30
  eval_freq: 10000
  pretrain: null
  seed: 0
  vec_env: dummy
