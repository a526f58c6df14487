"""tcmap: time-consistent surface maps for deformable-object shape control.

The method is that of Cuiral-Zueco & López-Nicolás, "Time Consistent Surface Mapping for
Deformable Object Shape Control", IEEE T-ASE 2025, doi:10.1109/TASE.2025.3529180.

Subpackages, data flowing one way:
``io`` (recordings in, results out) → ``perception`` (segment, mesh) → ``spectral``
(Laplacian, basis) → ``mapping`` (ZoomOut, time-consistent mapper) → ``control``;
``sim`` (ARAP model, renderer) produces synthetic recordings; ``cli`` is a thin click layer.
"""

from tcmap_cli.errors import TcmapError

__version__ = "0.1.0"

__all__ = ["TcmapError", "__version__"]
