# A 2-tube robot: the prototype of Baran et al. (Table I) without its outer tube, tubes 2 and 3
# at their prototype home (tips 35 and 50 mm past the front plate). The paper's 2-D task on it is
# (α2, ρ1 = ρ2): the inner tube's rotation and the pair's translation (ctr_oct_env.joints).
tubes:
  - curvature_per_m: 7.2
    curved_length_m: 0.155
    straight_length_m: 0.2
    outer_diameter_m: 0.002032
    wall_thickness_m: 0.000279
    youngs_modulus_pa: 60.0e9
    poisson_ratio: 0.33
  - curvature_per_m: 9.76
    curved_length_m: 0.2
    straight_length_m: 0.4
    outer_diameter_m: 0.00132
    wall_thickness_m: 0.00018
    youngs_modulus_pa: 60.0e9
    poisson_ratio: 0.33
home_tip_s_m: [0.035, 0.050]
