# ctr-oct benchmark --spec pixels: the pixel agent at the paper's precision, ξ = 10 µm (issue 23):
# the windowed recipe (configs/agents/sac_image_window.yaml: a SmallCNN SAC actor trained by DAgger
# from the shipped coordinate agent with its Jacobian finisher, under domain randomization, on
# CTROCT-Image-v1, ten rounds fitted over the latest five; chosen over sac_image.yaml on validation
# seeds), 5 training seeds, task xy; every run's model on 100 held-out episodes per
# condition at ξ = 10 µm, beside the paper's servo and the tuned servo at ξ = 10 µm. The
# coordinate agents at this ξ are the precision spec's.
name: pixels
description: The pixel agent (DAgger from the coordinate agent with its finisher) on CTROCT-Image-v1 at ξ = 10 µm, 5 seeds, task xy
agents:
  - {name: pixel, algo: sac, env: CTROCT-Image-v1, config: agents/sac_image_window.yaml}
seeds: [0, 1, 2, 3, 4]
tasks: [xy]
episodes: 100
conditions: [nominal, randomized]
servos: [servo, servo-tuned]
tolerance_um: 10
