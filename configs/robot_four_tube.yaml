# A 4-tube robot: the prototype of Baran et al. (Table I) with a fourth, innermost tube. The
# fourth tube is an assumption, not from the paper: a 0.80 mm x 0.10 mm NiTi tube (it fits tube
# 3's 0.96 mm bore and holds the 240 µm fiber), continuing Table I's progression: precurved at
# 12 /m over its last 250 mm, 600 mm of transmission (200 mm more than tube 3's), its tip 15 mm
# beyond tube 3's at home. The paper's 2-D task on it is (α4, ρ3 = ρ4) (ctr_oct_env.joints).
tubes:
  - curvature_per_m: 4.91
    curved_length_m: 0.12
    straight_length_m: 0.0
    outer_diameter_m: 0.003112
    wall_thickness_m: 0.000222
    youngs_modulus_pa: 60.0e9
    poisson_ratio: 0.33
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
  - curvature_per_m: 12.0
    curved_length_m: 0.25
    straight_length_m: 0.6
    outer_diameter_m: 0.0008
    wall_thickness_m: 0.0001
    youngs_modulus_pa: 60.0e9
    poisson_ratio: 0.33
home_tip_s_m: [0.020, 0.035, 0.050, 0.065]
