"""ALLIANCE and L-ALLIANCE as a distributed runtime: the library every process imports."""

__version__ = "0.1.0"
