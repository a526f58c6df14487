"""Simulation with ground truth: ARAP deformation model, RGB-D renderer, scenarios."""
