# PPO on CTROCT-Coords-v1 for every tolerance (issue 23): each training episode draws its ξ
# log-uniformly from 5-60 µm (task.tolerance_range_um) and the observation ends with it
# (task.observe_tolerance), so one agent serves the ξ a user picks at gym.make, e.g.
# gym.make("CTROCT-Coords-v1", config={"task": {"observe_tolerance": True, "tolerance_um": 10}}).
# ctr-oct train --algo ppo --env CTROCT-Coords-v1 --config configs/agents/ppo_coords_tolerance.yaml
# The hyperparameters are ppo_coords.yaml's, with more steps for the tight tolerances.
CTROCT-Coords-v1:
  n_envs: 16
  n_timesteps: !!float 2.5e5
  policy: MlpPolicy
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {task: xy, config: {task: {tolerance_range_um: [5, 60], observe_tolerance: true}}}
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
  eval_freq: 25000
  eval_episodes: 50
  checkpoint_freq: 100000
