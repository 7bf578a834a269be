"""fxval: validation of real-time rendering effects against physically based ground truth."""

__version__ = "0.1.0"
