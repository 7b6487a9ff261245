"""pinsert: behaviour trees for an uncalibrated, vision- and force-guided pin-insertion cell."""

__version__ = "0.1.0"
"""The package's version (pyproject.toml reads it from here)."""
