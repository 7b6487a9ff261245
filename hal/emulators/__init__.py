"""Protocol emulators of the cell's real devices (GRBL over a pty, fingertip force over CAN)."""
