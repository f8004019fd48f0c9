# PPO on CTROCT-Coords-v1, task "xy", evaluated with the Jacobian finisher (ctr_oct_env.agents
# .finish): the agent approaches; within 60 µm of the target a Jacobian fitted to its own last
# moves gives the final steps, as the paper's servo would, and no move lands inside the tolerance
# from farther than 3 ξ (it stops 2 ξ short first). Training is ppo_coords.yaml's (the
# finisher is not trained: it acts only where the saved model is evaluated).
# ctr-oct train --algo ppo --env CTROCT-Coords-v1 --config configs/agents/ppo_coords_finish.yaml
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
  finish: {threshold_um: 60, gain: 1.0, window: 8, max_condition: 50}
