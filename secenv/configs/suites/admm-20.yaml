# 20 generated worlds of three teams (secenv.worlds.random_world, seeds 0-19, regions kept
# 0.35 m from the generator's trajectories, which are then a witness that the secured ADMM
# problem has a solution), each replanned by the secured ADMM planner from its defaults: the
# matrix measures the planner's plans, not the generator's.
description: 20 generated three-team worlds replanned by the secured ADMM planner
worlds:
  - {generator: random_world, seeds: [0, 20], options: {teams: 3, robots_per_team: 1,
     clearance: 0.35}, planner: admm}
