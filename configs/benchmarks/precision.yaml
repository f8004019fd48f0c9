# ctr-oct benchmark --spec precision: the paper's precision, ξ = 10 µm (issue 23). PPO (the shipped
# config) and the residual PPO on the tuned servo (configs/agents/residual_ppo_coords.yaml), both
# trained at ξ = 10 µm, and the tolerance-conditioned PPO (configs/agents/ppo_coords_tolerance.yaml,
# trained over ξ = 5-60 µm, told ξ in its observation), and PPO with the Jacobian finisher
# (configs/agents/ppo_coords_finish.yaml: trained as ppo, evaluated with the finisher of
# ctr_oct_env.agents.finish), 5 training seeds each, task xy; every run's best model on 100
# held-out episodes per condition at ξ = 10 µm, beside the paper's servo and the tuned servo at
# ξ = 10 µm.
name: precision
description: PPO, the residual PPO on the tuned servo, the tolerance-conditioned PPO and PPO with the Jacobian finisher at ξ = 10 µm, 5 seeds each, task xy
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
tolerance_um: 10
