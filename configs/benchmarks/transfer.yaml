# ctr-oct benchmark --spec transfer (issue 25): what calibration buys the agents. PPO and SAC (the
# shipped configs) trained on the nominal simulator, on the simulator calibrated on a bench's log,
# and on that bench itself (the upper bound), 5 training seeds each; every run's best model and both
# servos on 100 held-out episodes of the bench (ctr_oct_env.calibration.transfer: the perturbed
# robot, probe and stages of ctr-oct bench calibration, and the fit of its 300-iteration log).
name: transfer
description: PPO and SAC trained on the nominal, the calibrated and the true simulator of a perturbed bench, evaluated on the bench, 5 seeds each, task xy
agents:
  - {name: ppo-nominal, algo: ppo, env: CTROCT-Coords-v1}
  - {name: ppo-calibrated, algo: ppo, env: CTROCT-Coords-v1, env_config: "calibration:calibrated"}
  - {name: ppo-bench, algo: ppo, env: CTROCT-Coords-v1, env_config: "calibration:bench"}
  - {name: sac-nominal, algo: sac, env: CTROCT-Coords-v1}
  - {name: sac-calibrated, algo: sac, env: CTROCT-Coords-v1, env_config: "calibration:calibrated"}
  - {name: sac-bench, algo: sac, env: CTROCT-Coords-v1, env_config: "calibration:bench"}
eval_config: "calibration:bench"
seeds: [0, 1, 2, 3, 4]
tasks: [xy]
episodes: 100
conditions: [nominal]
servos: [servo, servo-tuned]
