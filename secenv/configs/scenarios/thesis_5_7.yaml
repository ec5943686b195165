# Thesis Sec. 5.7: the sub-team planner secures the Fig. 3-2 map-exploration plan (same workspace,
# forbidden regions, horizon and speed as thesis_3_4_forbidden.yaml). Chapter 5 gives no
# co-observation radius; d_max is chosen here. With the audit's sensing-radius slack (a check
# accepts the robot anywhere within d_max of its co-observer), a waypoint closer than
# d_max + v_max dt / 2 to a forbidden region cannot be secured by any checkpoint spacing, so the
# unsecured input plan for this scenario keeps that clearance (see
# baselines/planners/flow/experiments.py) and d_max is kept small.
name: thesis_5_7
description: "Sec. 5.7: cross-trajectory co-observation for the Sec. 3.4 plan with forbidden regions"
bounds: [[0.0, 0.0], [10.0, 10.0]]
horizon: 100
dt: 1.0
v_max: 0.5
d_max: 0.25
forbidden:
  - {name: rect_a, vertices: [[2.5, 3.0], [4.0, 3.0], [4.0, 6.0], [2.5, 6.0]]}
  - {name: rect_b, vertices: [[5.5, 2.0], [8.0, 2.0], [8.0, 3.5], [5.5, 3.5]]}
teams:
  - {start: [1.0, 0.5], goal: [1.0, 9.5], robots: 1}
  - {start: [5.0, 0.5], goal: [5.0, 9.5], robots: 1}
  - {start: [9.0, 0.5], goal: [9.0, 9.5], robots: 1}
field: {spacing: 1.0, sigma_c: 1.0, gain: 1.0, sensing_range: 3.0, process_noise: 0.0}
