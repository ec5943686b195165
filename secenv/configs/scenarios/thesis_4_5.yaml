# Thesis Sec. 4.5, Fig. 4-5: the Sec. 3.4 setup (with its forbidden regions) plus a waypoint at
# [7, 7] that must be visited at any time of the mission, and co-observations of robots 1 and 2
# at t = 40 and robots 1 and 3 at t = 70. The thesis does not say which robot visits the
# waypoint; robot 3 (the nearest) is chosen here. Unstated values as in thesis_3_4_free.yaml.
name: thesis_4_5
description: "Sec. 4.5: waypoint [7, 7] and co-observations 1-2 at t=40, 1-3 at t=70"
bounds: [[0.0, 0.0], [10.0, 10.0]]
horizon: 100
dt: 1.0
v_max: 0.5
d_max: 1.0
forbidden:
  - {name: rect_a, vertices: [[2.5, 3.0], [4.0, 3.0], [4.0, 6.0], [2.5, 6.0]]}
  - {name: rect_b, vertices: [[5.5, 2.0], [8.0, 2.0], [8.0, 3.5], [5.5, 3.5]]}
teams:
  - {start: [1.0, 0.5], goal: [1.0, 9.5], robots: 1}
  - {start: [5.0, 0.5], goal: [5.0, 9.5], robots: 1}
  - {start: [9.0, 0.5], goal: [9.0, 9.5], robots: 1}
schedule:
  - {teams: [1, 2], t: 40}
  - {teams: [1, 3], t: 70}
waypoints:
  - {team: 3, position: [7.0, 7.0], window: [0, 100], radius: 0.0}
field: {spacing: 1.0, sigma_c: 1.0, gain: 1.0, sensing_range: 3.0, process_noise: 0.0}
