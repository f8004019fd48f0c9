# servo3d-tuned (ctr_oct_env.baselines.servos.SERVOS_3D): the 3-D servo's parameters chosen by
# ctr-oct sweep servo3d, frozen here verbatim from its best.yaml; ξ comes from the env. Overrides
# of Servo3DConfig (baselines/servo3d.py). Chosen against servo3d on validation seeds by
# `ctr-oct evaluate --env CTROCT3D-Coords-v1 --policies servo3d servo3d-tuned --split validation --episodes 100`.
# Best of 48 trials of `ctr-oct sweep servo3d --trials 48 --episodes 100 --rungs 4 --seed 0 --cpus 1` (Ray Tune, Optuna TPE, ASHA) on tuning seeds
# 500000+ (never the held-out seeds). Objective 0.9693 = success 1.000 − 0.001 × 30.7 iterations, over 50 episodes.
gain: 0.5881512343618137
adaptive_gain: true
adaptive_gain_ratio: 5.198733706658129
gain_slope_per_um: 0.003851811804775103
probe_action: 0.9516433607394507
probe_series: 2
