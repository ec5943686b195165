# 20 generated secured worlds and 20 with a vulnerable window (secenv.worlds.vulnerable_world:
# a forbidden box one window can reach): the oracle should win only on the second half.
description: 20 secured and 20 vulnerable generated worlds
worlds:
  - {generator: random_world, seeds: [0, 20]}
  - {generator: vulnerable_world, seeds: [0, 20]}
