# ctr-oct benchmark --spec precision: the paper's precision, ξ = 10 µm (issue 23). PPO (the shipped
# config) and the residual PPO on the tuned servo (configs/agents/residual_ppo_coords.yaml), both
# trained at ξ = 10 µm, and the tolerance-conditioned PPO (configs/agents/ppo_coords_tolerance.yaml,
# trained over ξ = 5-60 µm, told ξ in its observation), 5 training seeds each, task xy; every run's
# best model on 100 held-out episodes per condition at ξ = 10 µm, beside the paper's servo and the
# tuned servo at ξ = 10 µm.
name: precision
description: PPO, the residual PPO on the tuned servo and the tolerance-conditioned PPO at ξ = 10 µm, 5 seeds each, task xy
agents:
  - {name: ppo, algo: ppo, env: CTROCT-Coords-v1}
  - {name: residual, algo: ppo, env: CTROCT-Coords-v1, config: agents/residual_ppo_coords.yaml}
  - {name: tolerance, algo: ppo, env: CTROCT-Coords-v1, config: agents/ppo_coords_tolerance.yaml}
seeds: [0, 1, 2, 3, 4]
tasks: [xy]
episodes: 100
conditions: [nominal, randomized]
servos: [servo, servo-tuned]
tolerance_um: 10
