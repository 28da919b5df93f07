"""Simulation, real-robot effects, randomization, terrain and the Gymnasium envs.

Importing this package registers the Atlas envs with Gymnasium (the registration belongs with the envs, so
that the controller, which needs neither, never imports Gymnasium).
"""

from .rendering import choose_headless_gl

choose_headless_gl()  # before anything here imports MuJoCo

from .registration import register_envs  # noqa: E402

register_envs()
