# ctr-oct benchmark (the default spec): PPO and SAC on the coordinates env, 5 training seeds each,
# task xy, the shipped configs (configs/agents/); every run's best model on 100 held-out episodes
# per condition, next to the paper's servo and the tuned servo on the same episodes.
name: default
description: PPO and SAC on CTROCT-Coords-v1, 5 seeds each, task xy
agents:
  - {name: ppo, algo: ppo, env: CTROCT-Coords-v1}
  - {name: sac, algo: sac, env: CTROCT-Coords-v1}
seeds: [0, 1, 2, 3, 4]
tasks: [xy]
episodes: 100
conditions: [nominal, randomized]
servos: [servo, servo-tuned]
