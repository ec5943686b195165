"""Visualization in one place: scenario and plan figures (:mod:`~secenv.viz.plotting`), the
environment's renderer (:mod:`~secenv.viz.render`) and evaluation episodes as stills and
animations (:mod:`~secenv.viz.episodes`). matplotlib loads only when one of them is used."""
