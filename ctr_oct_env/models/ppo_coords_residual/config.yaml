CTROCT-Coords-v1:
  batch_size: 256
  clip_range: 0.2
  ent_coef: 0.0
  env_kwargs:
    config:
      task:
        tolerance_um: 10
    task: xy
  env_wrapper: ctr_oct_env.agents.wrappers.TrueSuccessBonus
  gae_lambda: 0.95
  gamma: 0.97
  learning_rate: lin_5e-4
  n_envs: 16
  n_epochs: 10
  n_steps: 128
  n_timesteps: 100000
  normalize: '{''norm_obs'': True, ''norm_reward'': True}'
  policy: MlpPolicy
  policy_kwargs:
    log_std_init: -1.0
    net_arch:
    - 64
    - 64
ctr_oct:
  algo: ppo
  checkpoint_freq: 100000
  distill: null
  eval_episodes: 50
  eval_freq: 20000
  pretrain: null
  residual:
    scale: 0.5
    servo: servo-tuned
  seed: 1
  vec_env: native
