"""upright360: gravity alignment and rotation-aware depth for equirectangular panoramas."""

__version__ = "0.1.0"
