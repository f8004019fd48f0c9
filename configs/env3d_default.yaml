# The 3-D envs' defaults (CTROCT3D-Coords-v1, CTROCT3D-Goal-v1; ctr_oct_env.envs.EnvConfig with a volume).
joints: {inputs: [alpha1, rho2, rho3]}     # chosen by ctr-oct bench jointsets (docs/3d.md)
sim:
  volume: {n_slices: 3, slice_spacing_m: 5.0e-5, a_scan_rate_hz: 76000.0, slice_overhead_s: 0.0}
  speeds: {linear_m_per_s: 2.0e-3, rotary_rad_per_s: 0.35, settle_s: 0.0}
task:
  tolerance_um: 30.0
  tip_range_um: 900.0
  max_out_of_plane_um: 200.0
  volume_half_um: 400.0
  min_target_distance_um: 150.0
  surface_clearance_um: 170.0   # the fiber (radius 120 µm) 50 µm clear of the sample: no contact model
max_step_um: 40.0
