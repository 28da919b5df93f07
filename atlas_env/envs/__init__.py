"""Simulation, real-robot effects, randomization, terrain and the Gymnasium envs."""

from .rendering import choose_headless_gl

choose_headless_gl()  # before anything here imports MuJoCo
