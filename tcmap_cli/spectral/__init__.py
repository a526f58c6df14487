"""Spectral geometry: cotangent Laplacian, lumped mass, Laplace–Beltrami eigenbasis."""

from tcmap_cli.spectral.basis import SpectralBasis, laplacian_basis
from tcmap_cli.spectral.laplacian import LaplaceOperator, cotangent_laplacian

__all__ = ["LaplaceOperator", "SpectralBasis", "cotangent_laplacian", "laplacian_basis"]
