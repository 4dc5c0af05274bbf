"""Transverse vibration of the axially moving viscoelastic string (Fung, Huang & Chen 1997)."""

__version__ = "0.1.0"
