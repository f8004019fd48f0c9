# The default configuration of every CTROCT-* env (equals ctr_oct_env.envs.default_config();
# a test checks it). Keys left out take their defaults: sim.robot is configs/robot_baran2017.yaml,
# sim.actuators configs/actuators_owis.yaml, sim.imaging configs/imaging_telesto2.yaml,
# sim.tracker configs/tracker_ncc.yaml. Use: gym.make("CTROCT-Coords-v1", config="configs/env_default.yaml")
task:
  task: xy                    # "x" | "y" | "xy": the paper's three protocols
  tolerance_um: 30.0          # success radius ξ, µm
  alpha3_range_rad: 0.35      # starts/targets drawn with |α3 - home| <= this, rad
  rho_range_m: 0.0012         # ... and |ρ - home| <= this, m
  min_target_distance_um: 150.0
  field_margin_px: 40.0
  max_out_of_plane_m: 4.0e-5
  max_tries: 500
  error_weight_per_um: 0.001  # dense reward -w * error_um
  success_bonus: 10.0
  failure_penalty: 20.0
sim:
  kinematics: compliant       # or "rigid"
  sample: cucumber            # cucumber | kiwi | grape
  sample_pool_size: 32        # episodes draw one of 32 seeded samples (0: a fresh one each)
  tip_depth_fraction: 0.35    # default probe: the home tip at 35 % of the depth
joints:
  inputs: [alpha3, rho23]     # the paper's actuated inputs: α3 and ρ2 = ρ3
  step: [0.05, 1.0e-4]        # Δα3 rad and Δρ m for |action| = 1
image_size_px: 64             # CTROCT-Image-v1 view size
trail_length: 30
randomization:
  enabled: false
