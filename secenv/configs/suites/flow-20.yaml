# 20 generated vulnerable worlds whose target box leaves every single step clear
# (secenv.worlds.vulnerable_world(seed, securable=True), seeds 0-19), each secured by the flow
# planner (Ch. 5) starting from the generator's plan: cross-trajectory robots add the checks
# that close the vulnerable windows. The matrix measures the flow planner's plans.
description: 20 vulnerable generated worlds secured by the flow planner from their plans
worlds:
  - {generator: vulnerable_world, seeds: [0, 20], options: {securable: true}, planner: flow,
     source: plan}
