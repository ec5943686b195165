# Thesis Sec. 3.4, Fig. 3-2: the Fig. 3-1 setup plus two rectangular forbidden regions
# (the thesis calls them obstacles / forbidden areas; the planner keeps waypoints and segments
# out of both). The figure is lost from the text, so the rectangles are placed here so that the
# Fig. 3-1 straight-line/boustrophedon trajectories cross them, as the thesis describes
# ("agent 2 moves from the right edge of the obstacle to its left"). Same unstated choices as
# thesis_3_4_free.yaml.
name: thesis_3_4_forbidden
description: "Sec. 3.4 with two rectangular forbidden regions"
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
field: {spacing: 1.0, sigma_c: 1.0, gain: 1.0, sensing_range: 3.0, process_noise: 0.0}
