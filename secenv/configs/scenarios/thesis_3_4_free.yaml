# Thesis Sec. 3.4, Fig. 3-1: map exploration with the velocity constraint only.
# From the thesis: 10 m x 10 m region, three robots, sigma_c = 1, information collected up to
# 3 m, v_max = 0.5 m per step (dt = 1 s), straight-line initialization from start to goal.
# Not given in the thesis, chosen here: the horizon T = 100 (Sec. 4.5 schedules co-observations
# at t = 40 and t = 70 in the same setup), start/goal positions (bottom to top edge), K = 1,
# a 1 m grid of field points (100 points), no process noise, d_max = 1 m.
name: thesis_3_4_free
description: "Sec. 3.4 baseline: 10 x 10 m, 3 robots, velocity constraint only"
bounds: [[0.0, 0.0], [10.0, 10.0]]
horizon: 100
dt: 1.0
v_max: 0.5
d_max: 1.0
teams:
  - {start: [1.0, 0.5], goal: [1.0, 9.5], robots: 1}
  - {start: [5.0, 0.5], goal: [5.0, 9.5], robots: 1}
  - {start: [9.0, 0.5], goal: [9.0, 9.5], robots: 1}
field: {spacing: 1.0, sigma_c: 1.0, gain: 1.0, sensing_range: 3.0, process_noise: 0.0}
