# PPO on CTROCT-Coords-v1, task "xy" (rl-baselines3-zoo format).
# ctr-oct train --algo ppo --env CTROCT-Coords-v1
# rl-zoo3 reads the env block as is: python -m rl_zoo3.train --algo ppo --env CTROCT-Coords-v1 \
#   --gym-packages ctr_oct_env -conf <this file> --seed 0 --eval-freq 20000 --eval-episodes 50
# The ctr_oct block (ignored by rl-zoo3) holds ctr-oct train's seed and cadences only.
# 16 envs of the native vector env x 128 steps = 2048 transitions per PPO update.
CTROCT-Coords-v1:
  n_envs: 16
  n_timesteps: !!float 1.5e5
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {task: xy}
  env_wrapper: ctr_oct_env.agents.wrappers.TrueSuccessBonus
  n_steps: 128
  batch_size: 256
  n_epochs: 10
  gamma: 0.97
  gae_lambda: 0.95
  learning_rate: lin_5e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}
ctr_oct:
  seed: 0
  eval_freq: 20000
  eval_episodes: 50
  checkpoint_freq: 100000
