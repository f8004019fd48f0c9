# ctr-oct benchmark --spec pixels: the default spec plus the pixel agent (PPO with the small
# CoordConv CNN on CTROCT-Image-v1, encoder pretraining included), 5 seeds each, task xy.
name: pixels
description: PPO and SAC on CTROCT-Coords-v1 and PPO on CTROCT-Image-v1, 5 seeds each, task xy
agents:
  - {name: ppo, algo: ppo, env: CTROCT-Coords-v1}
  - {name: sac, algo: sac, env: CTROCT-Coords-v1}
  - {name: pixel, algo: ppo, env: CTROCT-Image-v1}
seeds: [0, 1, 2, 3, 4]
tasks: [xy]
episodes: 100
conditions: [nominal, randomized]
servos: [servo, servo-tuned]
