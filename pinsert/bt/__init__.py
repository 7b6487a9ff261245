"""The behaviour-tree framework: skills base class, registry, YAML tree loader, runner, tick log."""
