# PPO on CTROCT3D-Coords-v1, the 3-D task (docs/3d.md) (rl-baselines3-zoo format).
# ctr-oct train --algo ppo --env CTROCT3D-Coords-v1
# 8 in-process envs x 256 steps = 2048 transitions per PPO update, as the 2-D config.
# BenchTimeCost charges each step its bench time (1 per s, training only), and gamma 0.95, as
# the 3-D SAC config: with the 2-D config's TrueSuccessBonus and gamma 0.97 PPO reached 3 % on
# its evaluations in 60,000 steps (episodes ending out_of_volume), with these 100 % by 100,000.
CTROCT3D-Coords-v1:
  n_envs: 8
  n_timesteps: 200000
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_wrapper: ctr_oct_env.agents.wrappers.BenchTimeCost
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.95
  gae_lambda: 0.95
  learning_rate: lin_5e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}
ctr_oct:
  seed: 0
  eval_freq: 20000
  eval_episodes: 30
  checkpoint_freq: 20000
  vec_env: dummy
