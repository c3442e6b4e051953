"""The paper's emotion-aware toy-sorting domain: domain.pddl, problem.pddl, generate.py."""
