"""Built-in skills: py_trees behaviours with ports, registered by name.

Each built-in registers in :data:`pinsert.bt.registry.SKILLS` through the ``pinsert.skills``
entry point group in ``pyproject.toml``, exactly as a skill of another package does.
"""
