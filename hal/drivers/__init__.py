"""Real device drivers: GRBL motion controllers, CAN force sensors, OpenCV cameras."""
