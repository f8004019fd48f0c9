CTROCT-Image-v0:
  batch_size: 128
  clip_range: 0.2
  ent_coef: 0.0
  env_kwargs:
    config: randomized
    task: xy
  env_wrapper: ctr_oct_env.agents.wrappers.TrueSuccessBonus
  gae_lambda: 0.95
  gamma: 0.97
  learning_rate: 0.0005
  n_envs: 2
  n_epochs: 4
  n_steps: 512
  n_timesteps: 100000
  normalize: '{''norm_obs'': False, ''norm_reward'': True}'
  policy: ctr_oct_env.agents.policies.SmallCNNPolicy
  policy_kwargs:
    features_extractor_kwargs:
      channels: 8
      features_dim: 64
    log_std_init: -1.0
    net_arch:
    - 64
    normalize_images: true
ctr_oct:
  algo: ppo
  checkpoint_freq: 50000
  eval_episodes: 30
  eval_freq: 20000
  pretrain:
    epochs: 10
    lr: 0.001
    samples: 20000
  seed: 0
  vec_env: subproc
