"""Hardware abstraction layer."""
