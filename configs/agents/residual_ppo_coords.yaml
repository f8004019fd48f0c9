# Residual PPO on the tuned servo (ctr_oct_env.agents.residual), CTROCT-Coords-v1, task "xy", at
# the paper's ξ = 10 µm: the executed action is the servo's command plus 0.5 × the agent's
# correction, held off while the servo probes (rl-baselines3-zoo format; rl-zoo3 cannot train it:
# the residual wrapper is ctr-oct train's).
# ctr-oct train --algo ppo --env CTROCT-Coords-v1 --config configs/agents/residual_ppo_coords.yaml
# The hyperparameters are ppo_coords.yaml's.
CTROCT-Coords-v1:
  n_envs: 16
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {task: xy, config: {task: {tolerance_um: 10}}}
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
  residual: {servo: servo-tuned, scale: 0.5}
