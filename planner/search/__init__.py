"""Temporal forward search: ``plan(task, time_limit=10.0, *, state=None, anytime=False) -> Plan``."""

from .search import NoPlanError, Timeout, Unsolvable, plan

__all__ = ["NoPlanError", "Timeout", "Unsolvable", "plan"]
