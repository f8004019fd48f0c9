# TD3 on CTROCT-Coords-v1, task "xy" (rl-baselines3-zoo format).
# ctr-oct train --algo td3 --env CTROCT-Coords-v1
# rl-zoo3 reads the env block as is: python -m rl_zoo3.train --algo td3 --env CTROCT-Coords-v1 \
#   --gym-packages ctr_oct_env -conf <this file> --seed 0 --eval-freq 5000 --eval-episodes 30
# The ctr_oct block (ignored by rl-zoo3) holds ctr-oct train's seed and cadences only.
CTROCT-Coords-v1:
  n_envs: 2
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  env_kwargs: {task: xy}
  env_wrapper: ctr_oct_env.agents.wrappers.TrueSuccessBonus
  learning_rate: !!float 1e-3
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
  train_freq: 2
  gradient_steps: 1
  noise_type: normal
  noise_std: 0.2
  policy_kwargs: {net_arch: [64, 64]}
ctr_oct:
  seed: 0
  eval_freq: 5000
  eval_episodes: 30
  checkpoint_freq: 25000
