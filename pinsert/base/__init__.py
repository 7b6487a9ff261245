"""Basics every layer uses: errors, clocks, YAML with locations, name registries."""
