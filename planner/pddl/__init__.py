"""PDDL 2.1 reading: ``parse_domain``, ``parse_problem`` and their ``PDDLError``."""

from . import ast
from .lexer import PDDLError
from .parser import parse_domain, parse_problem

__all__ = ["PDDLError", "ast", "parse_domain", "parse_problem", "load"]


def load(domain_path, problem_path):
    """Read and parse a domain and a problem file (checked against each other)."""
    with open(domain_path, encoding="utf-8") as f:
        domain = parse_domain(f.read(), str(domain_path))
    with open(problem_path, encoding="utf-8") as f:
        problem = parse_problem(f.read(), str(problem_path), domain)
    return domain, problem
