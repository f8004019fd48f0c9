# SAC + hindsight experience replay on CTROCT-Goal-v1, task "xy" (rl-baselines3-zoo format).
# The replay buffer is HerReplayBuffer with copy_info_dict=True: the Goal env's failure penalty
# reads info["failure"] (ctr-oct train --algo sac-her also enforces both).
# No VecNormalize: HER recomputes rewards from stored goals, which must stay unnormalized.
# ctr-oct train --algo sac-her --env CTROCT-Goal-v1
# rl-zoo3 reads the env block as is: python -m rl_zoo3.train --algo sac --env CTROCT-Goal-v1 \
#   --gym-packages ctr_oct_env -conf <this file> --seed 0 --eval-freq 5000 --eval-episodes 30
# The ctr_oct block (ignored by rl-zoo3) holds ctr-oct train's seed and cadences only.
CTROCT-Goal-v1:
  n_envs: 2
  n_timesteps: !!float 1e5
  policy: MultiInputPolicy
  normalize: false
  env_kwargs: {task: xy}
  learning_rate: !!float 1e-3
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
  tau: 0.02
  train_freq: 2
  gradient_steps: 1
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 4, goal_selection_strategy: future, copy_info_dict: true}
  policy_kwargs: {net_arch: [64, 64]}
ctr_oct:
  seed: 0
  eval_freq: 5000
  eval_episodes: 30
  checkpoint_freq: 25000
