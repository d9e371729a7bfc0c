"""Teach-by-showing workbench: demonstrations filmed by two cameras become robot programs."""

__version__ = "0.1.0"
