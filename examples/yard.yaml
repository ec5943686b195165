# A user's own world (issue 33): a 10 x 8 m yard, two one-robot teams crossing it, a forbidden
# shed in the middle, v_max 1, d_max 1, T 16 and one co-observation at t = 8.
# With this schedule no secure plan exists, whatever the trajectories (baselines.planners.admm.
# feasibility.coupled_window_bounds): the places at t = 8 from which both of a robot's windows
# (start -> t = 8 and t = 8 -> goal, 8 m of path each) miss the shed form thin bands along the
# left wall (x <= 1.8 m) for each robot, and once each robot's check accepts it anywhere within
# d_max = 1 m of the other (an attacker may stand anywhere there), no pair within 1 m is left.
#   secenv plan examples/yard.yaml --planner admm   exit 2 at once (0.2 s of checks), with that reason
#   secenv plan examples/yard.yaml                  tries the stages in turn; schedule synthesis
#                                                   (stage 2) finds a secure plan with co-observations
#                                                   at t = 4, 8, 12 and no extra robots
#   secenv plan examples/yard.yaml --planner admm --schedule fresh   the same from no schedule
name: yard
description: "a user's yard: 10 x 8 m, two crossing teams, a forbidden shed, one co-observation"
bounds: [[0.0, 0.0], [10.0, 8.0]]
horizon: 16
dt: 1.0
v_max: 1.0
d_max: 1.0
forbidden:
  - {name: shed, vertices: [[4.0, 3.0], [6.0, 3.0], [6.0, 5.0], [4.0, 5.0]]}
teams:
  - {start: [0.5, 0.5], goal: [9.5, 4.5], robots: 1}
  - {start: [0.5, 7.5], goal: [9.5, 3.5], robots: 1}
schedule:
  - {teams: [1, 2], t: 8}
field: {spacing: 1.0, sigma_c: 1.0, gain: 1.0, sensing_range: 3.0, process_noise: 0.0}
