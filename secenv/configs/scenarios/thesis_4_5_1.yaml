# Thesis Sec. 4.5.1, Figs. 4-6 and 4-7: co-observation schedule and reachability constraints.
# From the thesis: 8 m x 8 m region, Zone 1 an obstacle, Zones 2 and 3 forbidden, three robots,
# v_max = 0.5 m per step, horizon T = 20; robots 1 and 2 meet at t = 8 and t = 14, robots 2 and 3
# at t = 18; robot 3 is checked by a fixed camera (checkpoint) at t = 8.
# Not given (figures lost), chosen here: zone rectangles, starts on the bottom edge and goals on
# the top edge, d_max = 0.5 m, the camera position and its 0.5 m range, a 1 m field grid, K = 1,
# sigma_c = 1, 3 m sensing range. This is the default scenario of the environment.
# The thesis reports a secure plan for this schedule. With our first choice (d_max = 1 m, Zone 3
# across robot 1's start-goal line) none exists once the sensing-radius slack is counted: a robot
# verified within d_max of its verifier can be anywhere in that disk. The zones now sit near the
# side walls and d_max is 0.5 m; the ADMM planner then finds a secure plan
# (configs/plans/thesis_4_5_1_admm.json).
name: thesis_4_5_1
description: "Sec. 4.5.1: 8 x 8 m, obstacle Zone 1, forbidden Zones 2-3, T=20, schedule + camera"
bounds: [[0.0, 0.0], [8.0, 8.0]]
horizon: 20
dt: 1.0
v_max: 0.5
d_max: 0.5
obstacles:
  - {name: zone1, vertices: [[3.0, 3.0], [5.0, 3.0], [5.0, 4.5], [3.0, 4.5]]}
forbidden:
  - {name: zone2, vertices: [[7.2, 2.5], [7.9, 2.5], [7.9, 4.0], [7.2, 4.0]]}
  - {name: zone3, vertices: [[0.2, 4.0], [0.9, 4.0], [0.9, 5.0], [0.2, 5.0]]}
teams:
  - {start: [1.5, 0.5], goal: [1.5, 7.5], robots: 1}
  - {start: [4.0, 0.5], goal: [4.0, 7.5], robots: 1}
  - {start: [6.5, 0.5], goal: [5.5, 7.5], robots: 1}
schedule:
  - {teams: [1, 2], t: 8}
  - {teams: [1, 2], t: 14}
  - {teams: [2, 3], t: 18}
cameras:
  - {name: checkpoint, position: [5.5, 4.5], range: 0.5, times: [8], teams: [3]}
field: {spacing: 1.0, sigma_c: 1.0, gain: 1.0, sensing_range: 3.0, process_noise: 0.0}
attacker: {robots: null, from_time: 0}
