"""PDDL 2.1 reading: ``parse_domain``, ``parse_problem`` and their ``PDDLError``."""

from . import ast
from .lexer import PDDLError
from .parser import parse_domain, parse_problem

__all__ = ["PDDLError", "ast", "parse_domain", "parse_problem", "load"]


def load(domain_path, problem_path):
    """Read and parse a domain and a problem file (checked against each other)."""
    from planner.errors import read_source  # not UTF-8: a PDDLError naming file:line:col

    domain = parse_domain(read_source(domain_path), str(domain_path))
    problem = parse_problem(read_source(problem_path), str(problem_path), domain)
    return domain, problem
