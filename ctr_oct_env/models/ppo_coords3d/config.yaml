CTROCT3D-Coords-v0:
  batch_size: 256
  clip_range: 0.2
  ent_coef: 0.0
  env_kwargs: {}
  env_wrapper: ctr_oct_env.agents.wrappers.BenchTimeCost
  gae_lambda: 0.95
  gamma: 0.95
  learning_rate: lin_5e-4
  n_envs: 8
  n_epochs: 10
  n_steps: 256
  n_timesteps: 200000
  normalize: '{''norm_obs'': True, ''norm_reward'': True}'
  policy: MlpPolicy
  policy_kwargs:
    log_std_init: -1.0
    net_arch:
    - 64
    - 64
ctr_oct:
  algo: ppo
  checkpoint_freq: 20000
  eval_episodes: 30
  eval_freq: 20000
  pretrain: null
  seed: 0
  vec_env: dummy
