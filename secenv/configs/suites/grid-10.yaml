# 10 generated worlds planned on the grid alone (APMAPF, issue 20): the attack-proof grid plan
# against the covering attacker, one cell (v_max dt) per step, its meetings as the schedule
# (planner apmapf; the scenario's own schedule is not used). The worlds:
# random_world(seed, teams=2, robots_per_team=1, meet=1.0, forbidden=4, clearance=0.5,
# cameras=False), the first 10 of the 11 seeds of 0-59 whose worlds have forbidden regions and
# a covering grid plan of T + 1 positions (of the other 49, 42 have no region, and for 7 the SAT
# solver proves that no such plan exists). The matrix measures the scripted and trained
# attackers against APMAPF plans in the same env as every other plan.
description: 10 generated worlds with forbidden regions, planned by the APMAPF grid stage alone
worlds:
  - {generator: random_world, seeds: [6, 7], planner: apmapf, options: {teams: 2, robots_per_team: 1, meet: 1.0, forbidden: 4, clearance: 0.5, cameras: false}}
  - {generator: random_world, seeds: [23, 25], planner: apmapf, options: {teams: 2, robots_per_team: 1, meet: 1.0, forbidden: 4, clearance: 0.5, cameras: false}}
  - {generator: random_world, seeds: [26, 27], planner: apmapf, options: {teams: 2, robots_per_team: 1, meet: 1.0, forbidden: 4, clearance: 0.5, cameras: false}}
  - {generator: random_world, seeds: [35, 39], planner: apmapf, options: {teams: 2, robots_per_team: 1, meet: 1.0, forbidden: 4, clearance: 0.5, cameras: false}}
  - {generator: random_world, seeds: [40, 41], planner: apmapf, options: {teams: 2, robots_per_team: 1, meet: 1.0, forbidden: 4, clearance: 0.5, cameras: false}}
  - {generator: random_world, seeds: [42, 43], planner: apmapf, options: {teams: 2, robots_per_team: 1, meet: 1.0, forbidden: 4, clearance: 0.5, cameras: false}}
