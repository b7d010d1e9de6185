"""soilstudy: calibration of discrete-element soil models run with YADE."""

__version__ = "0.1.0"
