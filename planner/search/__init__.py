"""Temporal forward search: ``plan(task, state=None, time_limit=10.0, anytime=False) -> Plan``."""

from .search import NoPlanError, Timeout, Unsolvable, plan

__all__ = ["NoPlanError", "Timeout", "Unsolvable", "plan"]
