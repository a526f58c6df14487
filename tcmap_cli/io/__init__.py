"""Recordings in, results out."""

from tcmap_cli.io.atomic import atomic_path
from tcmap_cli.io.mesh_io import MESH_SUFFIXES, load_mesh, save_mesh

__all__ = ["MESH_SUFFIXES", "atomic_path", "load_mesh", "save_mesh"]
