"""Bundled PDDL domains (data files beside small generators)."""
