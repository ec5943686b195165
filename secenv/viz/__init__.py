"""Visualization in one place: scenario and plan figures (:mod:`~secenv.viz.plotting`), the
environment's renderer (:mod:`~secenv.viz.render`), evaluation episodes as stills and
animations (:mod:`~secenv.viz.episodes`), an episode as a self-contained HTML viewer
(:mod:`~secenv.viz.viewer`) and :func:`record`, one episode of a plan against an attacker to a
GIF or a viewer (:mod:`~secenv.viz.recording`). matplotlib loads only when one of them is used."""

from secenv.viz.recording import record, record_episode, write_episode

__all__ = ["record", "record_episode", "write_episode"]
