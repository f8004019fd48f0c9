# The pixel agent's one-run recipe, what `ctr-oct benchmark --spec pixels` trains: configs/agents/
# sac_image.yaml with a longer DAgger schedule, ten rounds, each fit over the latest five rounds'
# pairs (agents/distill.py, window), the actor warm across rounds. One run for what the shipped
# model took two chained runs of sac_image.yaml to learn; chosen over single sac_image.yaml runs
# on validation seeds (docs/agents.md). About twice a sac_image.yaml run's time.
# ctr-oct train --algo sac --env CTROCT-Image-v1 --config configs/agents/sac_image_window.yaml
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
  distill: {teacher: finish, rounds: 10, samples: 6000, epochs: 10, lr: 0.001, batch_size: 128,
            window: 5}
  eval_freq: 10000
  eval_episodes: 30
  checkpoint_freq: 10000
  vec_env: dummy
