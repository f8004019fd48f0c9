CTROCT-Image-v1:
  batch_size: 128
  buffer_size: 1000
  env_kwargs:
    config:
      randomization:
        enabled: true
      task:
        tolerance_um: 10.0
    task: xy
  gamma: 0.95
  learning_starts: 1000
  n_envs: 1
  n_timesteps: 0
  normalize: false
  policy: CnnPolicy
  policy_kwargs:
    features_extractor_class: ctr_oct_env.agents.policies.SmallCNN
    features_extractor_kwargs:
      channels: 8
      features_dim: 64
    net_arch:
    - 64
    - 64
    normalize_images: true
ctr_oct:
  algo: sac
  checkpoint_freq: 10000
  distill:
    batch_size: 128
    epochs: 10
    lr: 0.001
    rounds: 5
    samples: 6000
    teacher: finish
  eval_episodes: 30
  eval_freq: 10000
  finish: null
  pretrain: null
  residual: null
  seed: 2
  vec_env: dummy
