"""A compact PDDL 2.1 temporal planner and plan validator (knows nothing of audio)."""

__version__ = "0.1.0"
