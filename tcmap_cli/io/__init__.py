"""Recordings in, results out."""

from tcmap_cli.io.atomic import atomic_path
from tcmap_cli.io.frames import CameraIntrinsics, RgbdFrame
from tcmap_cli.io.mesh_io import MESH_SUFFIXES, load_mesh, save_mesh
from tcmap_cli.io.pairing import PairingStats
from tcmap_cli.io.recording import Recording, open_recording, parse_intrinsics
from tcmap_cli.io.streams import Streams

__all__ = [
    "MESH_SUFFIXES",
    "CameraIntrinsics",
    "PairingStats",
    "Recording",
    "RgbdFrame",
    "Streams",
    "atomic_path",
    "load_mesh",
    "open_recording",
    "parse_intrinsics",
    "save_mesh",
]
