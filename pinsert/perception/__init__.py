"""Perception and geometry: image analysis, the grasp and camera geometry, connector layouts."""
