"""pinsert core."""
