# ctr-oct benchmark --spec precision_5um: the precision spec (precision.yaml) at ξ = 5 µm, half the
# paper's precision along X, still above the floor the stages and the tracker leave
# (docs/stages.md). The spec's tolerance_um replaces the training configs' ξ (the tolerance-
# conditioned PPO draws its ξ per episode over 5-60 µm all the same: it is told ξ = 5 µm here).
# The finisher's settings are the ones chosen on tuning seeds at ξ = 10 µm (not retuned here).
name: precision_5um
description: PPO, the residual PPO on the tuned servo, the tolerance-conditioned PPO and PPO with the Jacobian finisher at ξ = 5 µm, 5 seeds each, task xy
agents:
  - {name: ppo, algo: ppo, env: CTROCT-Coords-v1}
  - {name: residual, algo: ppo, env: CTROCT-Coords-v1, config: agents/residual_ppo_coords.yaml}
  - {name: tolerance, algo: ppo, env: CTROCT-Coords-v1, config: agents/ppo_coords_tolerance.yaml}
  - {name: finish, algo: ppo, env: CTROCT-Coords-v1, config: agents/ppo_coords_finish.yaml}
seeds: [0, 1, 2, 3, 4]
tasks: [xy]
episodes: 100
conditions: [nominal, randomized]
servos: [servo, servo-tuned]
tolerance_um: 5
