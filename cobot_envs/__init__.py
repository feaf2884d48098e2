"""cobot-envs: zero-g simulation and learning suite for Space CoBot free-flyer fleets."""

__version__ = "0.1.0"
