"""Segmentation of the object in RGB-D frames and meshing of its visible surface."""
