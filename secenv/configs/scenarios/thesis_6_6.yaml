# Thesis Sec. 6.6, Figs. 6-2 to 6-5: online tasks served by a sub-team.
# From the thesis: the Sec. 4.5 / 4.5.1 setup, 8 x 8 square with the origin at the bottom-left
# corner, Zone 1 an obstacle and Zone 2 forbidden (Zone 3 is not mentioned in Sec. 6.6 and is
# left out), v_max = 0.5, T = 20, the Fig. 4-7 co-observation plan (teams 1-2 at t = 8 and 14,
# teams 2-3 at t = 18); team 1 has three robots, teams 2 and 3 one each; four online tasks:
# at t = 4 task 1 at (-1, 3) and task 4 at (6, 3); at t = 15 task 2 at (2, 6.5), task 3 at (0, 6).
# Contradictions resolved here:
#  - (-1, 3) lies outside the 8 x 8 world whose origin is a corner: task 1 is put at (1, 3),
#    mirrored into the world (the thesis figure shows it left of team 1's path).
#  - the thesis reports a regroup at t = 24, after the horizon T = 20; regroup steps are
#    computed by secenv.security.regroup_table and are always <= T.
# Not given, chosen here: task radius 0.3 m and a lifetime of 5 steps; zone geometry, starts,
# goals, d_max and field parameters as in thesis_4_5_1.yaml.
# (Note, issue 14: these are thesis_4_5_1.yaml's *first* choice (commit 70f73a0: d_max = 1 m,
# Zone 2 at x 6.5-7.5), which it later changed because no secure plan existed; team 3's goal is
# (6.5, 7.5) here and the Sec. 4.5.1 camera is left out.) Security: with this schedule no plan
# is secure, whatever the trajectories: team 3's window from its start to the co-observation at
# t = 18 reaches Zone 2 (1.5 m from its start, then at most 6.5 m to its position at t = 18,
# within the 9 m of 18 steps); `secenv plan thesis_6_6 --planner admm` says so and exits 2
# (with no --planner the front door goes on to the flow planner). The secured plan
# configs/plans/thesis_6_6_admm.json keeps this scenario unchanged and adds two co-observations
# to its own verification events (teams 2-3 at t = 5, teams 1-3 at t = 13; its metadata has
# the command line).
name: thesis_6_6
description: "Sec. 6.6: online tasks, team 1 of three robots, teams 2 and 3 of one"
bounds: [[0.0, 0.0], [8.0, 8.0]]
horizon: 20
dt: 1.0
v_max: 0.5
d_max: 1.0
obstacles:
  - {name: zone1, vertices: [[3.0, 3.0], [5.0, 3.0], [5.0, 4.5], [3.0, 4.5]]}
forbidden:
  - {name: zone2, vertices: [[6.5, 2.0], [7.5, 2.0], [7.5, 4.0], [6.5, 4.0]]}
teams:
  - {start: [1.5, 0.5], goal: [1.5, 7.5], robots: 3}
  - {start: [4.0, 0.5], goal: [4.0, 7.5], robots: 1}
  - {start: [6.5, 0.5], goal: [6.5, 7.5], robots: 1}
schedule:
  - {teams: [1, 2], t: 8}
  - {teams: [1, 2], t: 14}
  - {teams: [2, 3], t: 18}
field: {spacing: 1.0, sigma_c: 1.0, gain: 1.0, sensing_range: 3.0, process_noise: 0.0}
tasks:
  kind: scripted
  items:
    # listed in the thesis's numbering (task k is item k)
    - {t: 4, position: [1.0, 3.0], radius: 0.3, lifetime: 5}   # task 1
    - {t: 15, position: [2.0, 6.5], radius: 0.3, lifetime: 5}  # task 2
    - {t: 15, position: [0.0, 6.0], radius: 0.3, lifetime: 5}  # task 3
    - {t: 4, position: [6.0, 3.0], radius: 0.3, lifetime: 5}   # task 4
attacker: {robots: null, from_time: 0}
