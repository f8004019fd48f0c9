# SAC on CTROCT-Coords-v1, task "xy" (rl-baselines3-zoo format).
# ctr-oct train --algo sac --env CTROCT-Coords-v1
# rl-zoo3 reads the env block as is: python -m rl_zoo3.train --algo sac --env CTROCT-Coords-v1 \
#   --gym-packages ctr_oct_env -conf <this file> --seed 0 --eval-freq 5000 --eval-episodes 30
# The ctr_oct block (ignored by rl-zoo3) holds ctr-oct train's seed and cadences only.
# 16 envs of the native vector env; train_freq 2 x 16 envs = 32 transitions per 8 gradient
# steps keeps the shipped run's update-to-data ratio (1 gradient step per 4 transitions).
CTROCT-Coords-v1:
  n_envs: 16
  n_timesteps: 20000
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  env_kwargs: {task: xy}
  learning_rate: !!float 1e-3
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
  tau: 0.02
  train_freq: 2
  gradient_steps: 8
  policy_kwargs: {net_arch: [64, 64]}
ctr_oct:
  seed: 0
  eval_freq: 5000
  eval_episodes: 30
  checkpoint_freq: 25000
