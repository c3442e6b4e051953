"""PDDL 2.1 domains and problems to the ``ast`` tree, with positioned errors.

The parser checks what it can without grounding: declared predicates, functions,
types, objects and variables, arities, and the features it supports. Anything
outside the supported fragment is refused by name instead of being ignored.
"""

from __future__ import annotations

import re

from . import ast
from .lexer import PDDLError, SList, Token, read_sexpr

SUPPORTED_REQUIREMENTS = {
    ":strips", ":typing", ":negative-preconditions", ":equality", ":numeric-fluents",
    ":fluents", ":durative-actions", ":duration-inequalities", ":conditional-effects",
    ":adl", ":universal-effects", ":object-fluents-free", ":disjunctive-preconditions",
    ":existential-preconditions", ":universal-preconditions", ":quantified-preconditions",
    ":timed-initial-literals", ":continuous-effects",
}
REFUSED_REQUIREMENTS = {
    ":derived-predicates": "derived predicates",
    ":preferences": "preferences",
    ":constraints": "state trajectory constraints",
    ":action-costs": "action costs",
    ":object-fluents": "object fluents",
    ":time": "continuous time (:time)",
}
NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
COMPARISONS = ("<", "<=", "=", ">=", ">")
ASSIGN_OPS = ("assign", "increase", "decrease", "scale-up", "scale-down")


class _Reader:
    """Shared helpers: positioned errors and small shape checks."""

    def __init__(self, source: str):
        self.source = source

    def error(self, node, message: str) -> PDDLError:
        return PDDLError(self.source, node.line, node.column, message)

    def word(self, node, what: str) -> str:
        if not isinstance(node, Token):
            raise self.error(node, f"expected {what}, found a list")
        return node.text

    def slist(self, node, what: str) -> SList:
        if not isinstance(node, SList):
            raise self.error(node, f"expected {what}, found '{node.text}'")
        return node

    def head(self, node: SList) -> str:
        if not node:
            raise self.error(node, "empty list '()'")
        return self.word(node[0], "a keyword")

    def typed_list(self, items, allow_vars: bool) -> list[ast.TypedName]:
        """``a b - t c - (either u v) d`` -> TypedNames (untyped ones are 'object')."""
        out: list[ast.TypedName] = []
        pending: list[Token] = []
        i = 0
        while i < len(items):
            it = items[i]
            if isinstance(it, Token) and it.text == "-":
                if i + 1 >= len(items):
                    raise self.error(it, "'-' without a type")
                types = self.type_spec(items[i + 1])
                if not pending:
                    raise self.error(it, "'-' without names before it")
                out += [ast.TypedName(t.text, types) for t in pending]
                pending = []
                i += 2
                continue
            name = self.word(it, "a name")
            if allow_vars != name.startswith("?"):
                raise self.error(it, f"expected a {'variable' if allow_vars else 'name'}, found '{name}'")
            pending.append(it)
            i += 1
        out += [ast.TypedName(t.text) for t in pending]
        return out

    def type_spec(self, node) -> tuple[str, ...]:
        if isinstance(node, Token):
            return (node.text,)
        if self.head(node) != "either":
            raise self.error(node, "expected a type or (either ...)")
        return tuple(self.word(t, "a type") for t in node[1:])

    def sections(self, top: SList, kind: str) -> tuple[str, list[SList]]:
        if self.head(top) != "define" or len(top) < 2:
            raise self.error(top, "expected (define ...)")
        header = self.slist(top[1], f"({kind} NAME)")
        if self.head(header) != kind or len(header) != 2:
            raise self.error(header, f"expected ({kind} NAME)")
        return self.word(header[1], "a name"), [self.slist(s, "a section") for s in top[2:]]


class _Scope(_Reader):
    """Reads conditions, expressions and effects against a domain's vocabulary."""

    def __init__(self, source: str, predicates, functions, constants, types):
        super().__init__(source)
        self.predicates = predicates
        self.functions = functions
        self.constants = constants
        self.types = types

    # terms
    def term(self, node, variables: dict[str, tuple[str, ...]]) -> str:
        name = self.word(node, "a term")
        if name.startswith("?"):
            if name not in variables:
                raise self.error(node, f"undeclared variable '{name}'")
        elif name not in self.constants:
            raise self.error(node, f"unknown object or constant '{name}'")
        return name

    def atom(self, node: SList, variables) -> ast.Atom:
        pred = self.head(node)
        if pred not in self.predicates:
            raise self.error(node, f"unknown predicate '{pred}'")
        args = tuple(self.term(t, variables) for t in node[1:])
        if len(args) != len(self.predicates[pred]):
            raise self.error(node, f"predicate '{pred}' takes {len(self.predicates[pred])} arguments, got {len(args)}")
        return ast.Atom(pred, args)

    # numeric expressions
    def expr(self, node, variables, durative: bool = False) -> ast.NumExpr:
        if isinstance(node, Token):
            if NUMBER.match(node.text):
                return ast.Number(float(node.text))
            if node.text == "?duration":
                if not durative:
                    raise self.error(node, "'?duration' outside a durative action")
                return ast.DurationVar()
            if node.text in self.functions and not self.functions[node.text]:
                return ast.FluentRef(node.text, ())
            if node.text.startswith("?"):
                raise self.error(node, f"variable '{node.text}' used as a number (object fluents are not supported)")
            raise self.error(node, f"expected a number or a fluent, found '{node.text}'")
        op = self.head(node)
        if op in ("+", "-", "*", "/"):
            args = [self.expr(a, variables, durative) for a in node[1:]]
            if op == "-" and len(args) == 1:
                return ast.Negate(args[0])
            if len(args) < 2 or (op in "-/" and len(args) != 2):
                raise self.error(node, f"'{op}' with {len(args)} arguments")
            result = args[0]
            for a in args[1:]:
                result = ast.BinaryOp(op, result, a)
            return result
        if op == "total-time" and len(node) == 1:
            return ast.TotalTime()
        if op not in self.functions:
            raise self.error(node, f"unknown function '{op}'")
        args = tuple(self.term(t, variables) for t in node[1:])
        if len(args) != len(self.functions[op]):
            raise self.error(node, f"function '{op}' takes {len(self.functions[op])} arguments, got {len(args)}")
        return ast.FluentRef(op, args)

    def rate(self, node, variables) -> ast.NumExpr:
        """The rate of a continuous effect: ``#t``, ``(* #t E)`` or ``(* E #t)``."""
        if isinstance(node, Token) and node.text == "#t":
            return ast.Number(1.0)
        if isinstance(node, SList) and len(node) == 3 and self.head(node) == "*":
            a, b = node[1], node[2]
            if isinstance(a, Token) and a.text == "#t" and not _mentions_t(b):
                return self.expr(b, variables, True)
            if isinstance(b, Token) and b.text == "#t" and not _mentions_t(a):
                return self.expr(a, variables, True)
        raise self.error(node, "unsupported feature: continuous change other than #t, (* #t E) or (* E #t)")

    def _is_numeric(self, node) -> bool:
        if isinstance(node, SList):
            return True
        return bool(NUMBER.match(node.text)) or node.text == "?duration" or node.text in self.functions

    # conditions
    def condition(self, node, variables, durative: bool = False, timed: bool = False) -> ast.Condition:
        node = self.slist(node, "a condition")
        if not node:
            return ast.And(())
        op = self.head(node)
        if op == "and":
            return ast.And(tuple(self.condition(c, variables, durative, timed) for c in node[1:]))
        if op in ("forall", "exists"):  # above 'at start' too: (forall (?x) (at start ...))
            if len(node) != 3:
                raise self.error(node, f"expected ({op} (VARIABLES) CONDITION)")
            params = self.typed_list(self.slist(node[1], "(VARIABLES)"), allow_vars=True)
            self.check_types(node[1], params)
            inner = dict(variables) | {p.name: p.types for p in params}
            return ast.Quantified(op, tuple(params), self.condition(node[2], inner, durative, timed))
        if durative and not timed:
            if op == "at" and len(node) == 3 and isinstance(node[1], Token) and node[1].text in ("start", "end"):
                return ast.Timed(node[1].text, self.condition(node[2], variables, durative, True))
            if op == "over" and len(node) == 3 and isinstance(node[1], Token) and node[1].text == "all":
                return ast.Timed("all", self.condition(node[2], variables, durative, True))
            raise self.error(node, "a durative action's condition needs 'at start', 'over all' or 'at end'")
        if op == "not":
            if len(node) != 2:
                raise self.error(node, "'not' takes one argument")
            return ast.Not(self.condition(node[1], variables, durative, timed))
        if op == "or":
            return ast.Or(tuple(self.condition(c, variables, durative, timed) for c in node[1:]))
        if op == "imply":
            if len(node) != 3:
                raise self.error(node, "'imply' takes two arguments")
            return ast.Imply(self.condition(node[1], variables, durative, timed),
                             self.condition(node[2], variables, durative, timed))
        if op in COMPARISONS:
            if len(node) != 3:
                raise self.error(node, f"'{op}' takes two arguments")
            if op == "=" and not self._is_numeric(node[1]) and not self._is_numeric(node[2]):
                return ast.Atom("=", (self.term(node[1], variables), self.term(node[2], variables)))
            return ast.Comparison(op, self.expr(node[1], variables, durative),
                                  self.expr(node[2], variables, durative))
        if op == "at" and len(node) == 3 and isinstance(node[1], Token) and NUMBER.match(node[1].text):
            raise self.error(node, "a timed literal '(at TIME ...)' belongs in :init only")
        return self.atom(node, variables)

    # effects
    def effects(self, node, variables, durative: bool = False, timed: bool = False) -> list[ast.Effect]:
        node = self.slist(node, "an effect")
        if not node:
            return []
        op = self.head(node)
        if op == "and":
            out: list[ast.Effect] = []
            for e in node[1:]:
                out += self.effects(e, variables, durative, timed)
            return out
        if op == "forall":
            if len(node) != 3:
                raise self.error(node, "expected (forall (VARS) EFFECT)")
            params = self.typed_list(self.slist(node[1], "(VARIABLES)"), allow_vars=True)
            self.check_types(node[1], params)
            inner = dict(variables) | {p.name: p.types for p in params}
            return [ast.ForallEffect(tuple(params), tuple(self.effects(node[2], inner, durative, timed)))]
        if op == "when":
            if len(node) != 3:
                raise self.error(node, "expected (when CONDITION EFFECT)")
            cond = self.condition(node[1], variables, durative, timed)
            return [ast.WhenEffect(cond, tuple(self.effects(node[2], variables, durative, timed)))]
        if durative and not timed:
            if op == "at" and len(node) == 3 and isinstance(node[1], Token) and node[1].text in ("start", "end"):
                return [ast.TimedEffect(node[1].text, e)
                        for e in self.effects(node[2], variables, durative, True)]
            if op in ("increase", "decrease") and len(node) == 3 and _mentions_t(node[2]):
                fluent = self.expr(node[1], variables, durative)
                if not isinstance(fluent, ast.FluentRef):
                    raise self.error(node, f"'{op}' must change a fluent")
                return [ast.ContinuousEffect(op, fluent, self.rate(node[2], variables))]
            raise self.error(node, "a durative action's effect needs 'at start' or 'at end'")
        if op == "not":
            if len(node) != 2:
                raise self.error(node, "'not' takes one argument")
            return [ast.AtomEffect(self.atom(self.slist(node[1], "an atom"), variables), False)]
        if op in ASSIGN_OPS:
            if len(node) != 3:
                raise self.error(node, f"'{op}' takes two arguments")
            fluent = self.expr(node[1], variables, durative)
            if not isinstance(fluent, ast.FluentRef):
                raise self.error(node, f"'{op}' must change a fluent")
            return [ast.NumericEffect(op, fluent, self.expr(node[2], variables, durative))]
        return [ast.AtomEffect(self.atom(node, variables), True)]

    def check_types(self, where, names: list[ast.TypedName]) -> None:
        for n in names:
            for t in n.types:
                if t not in self.types:
                    raise self.error(where, f"unknown type '{t}'")


def _mentions_t(node) -> bool:
    if isinstance(node, Token):
        return node.text == "#t"
    return any(_mentions_t(x) for x in node)


def _requirements(r: _Reader, section: SList) -> tuple[str, ...]:
    reqs = []
    for tok in section[1:]:
        name = r.word(tok, "a requirement")
        if name in REFUSED_REQUIREMENTS:
            raise r.error(tok, f"unsupported requirement {name}: {REFUSED_REQUIREMENTS[name]}")
        if name not in SUPPORTED_REQUIREMENTS:
            raise r.error(tok, f"unsupported requirement {name}")
        reqs.append(name)
    return tuple(reqs)


def parse_domain(text: str, source: str = "<domain>") -> ast.Domain:
    """Parse a PDDL domain; raises PDDLError(source:line:col: ...) on bad or unsupported input."""
    r = _Reader(source)
    top = read_sexpr(text, source)
    name, sections = r.sections(top, "domain")
    reqs: tuple[str, ...] = ()
    types: dict[str, tuple[str, ...]] = {"object": ()}
    constants: list[ast.TypedName] = []
    predicates: dict[str, tuple[ast.TypedName, ...]] = {}
    functions: dict[str, tuple[ast.TypedName, ...]] = {}
    action_nodes: list[SList] = []
    for sec in sections:
        key = r.head(sec)
        if key == ":requirements":
            reqs = _requirements(r, sec)
        elif key == ":types":
            for t in r.typed_list(sec[1:], allow_vars=False):
                types[t.name] = tuple(p for p in t.types if p != t.name) if t.name != "object" else ()
                for p in t.types:
                    types.setdefault(p, ("object",) if p != "object" else ())
        elif key == ":constants":
            constants += r.typed_list(sec[1:], allow_vars=False)
        elif key == ":predicates":
            for p in sec[1:]:
                p = r.slist(p, "(PREDICATE ?args)")
                predicates[r.head(p)] = tuple(r.typed_list(p[1:], allow_vars=True))
        elif key == ":functions":
            items = list(sec[1:])
            i = 0
            while i < len(items):
                f = r.slist(items[i], "(FUNCTION ?args)")
                functions[r.head(f)] = tuple(r.typed_list(f[1:], allow_vars=True))
                i += 1
                if i < len(items) and isinstance(items[i], Token) and items[i].text == "-":
                    if i + 1 >= len(items) or r.word(items[i + 1], "a type") != "number":
                        raise r.error(items[i], "unsupported feature: object fluents (function type other than number)")
                    i += 2
        elif key in (":action", ":durative-action"):
            action_nodes.append(sec)
        elif key == ":derived":
            raise r.error(sec, "unsupported feature: derived predicates (:derived)")
        else:
            raise r.error(sec, f"unknown or unsupported domain section '{key}'")
    for t, parents in types.items():
        for p in parents:
            if p not in types:
                raise r.error(top, f"type '{t}' has unknown parent '{p}'")
    scope = _Scope(source, predicates, functions, {c.name: c.types for c in constants}, types)
    predicates.setdefault("=", (ast.TypedName("?a"), ast.TypedName("?b")))
    for params in list(predicates.values()) + list(functions.values()):
        scope.check_types(top, list(params))
    scope.check_types(top, constants)
    actions = tuple(_action(scope, a) for a in action_nodes)
    del predicates["="]
    return ast.Domain(name, reqs, types, tuple(constants), predicates, functions, actions, source)


def _action(s: _Scope, node: SList) -> ast.Action | ast.DurativeAction:
    durative = s.head(node) == ":durative-action"
    if len(node) < 2:
        raise s.error(node, "action without a name")
    name = s.word(node[1], "an action name")
    fields: dict[str, object] = {}
    i = 2
    while i < len(node):
        key = s.word(node[i], "an action keyword")
        if i + 1 >= len(node):
            raise s.error(node[i], f"'{key}' without a value")
        fields[key] = node[i + 1]
        i += 2
    allowed = {":parameters", ":duration", ":condition", ":effect"} if durative else \
        {":parameters", ":precondition", ":effect"}
    for key in fields:
        if key not in allowed:
            raise s.error(node, f"unknown keyword '{key}' in action '{name}'")
    params = s.typed_list(s.slist(fields[":parameters"], "(PARAMETERS)"), True) if ":parameters" in fields else []
    s.check_types(node, params)
    variables = {p.name: p.types for p in params}
    empty = SList([], node.line, node.column)
    effects = tuple(s.effects(fields.get(":effect", empty), variables, durative))
    if not durative:
        pre = s.condition(fields.get(":precondition", empty), variables)
        return ast.Action(name, tuple(params), pre, effects, node.line)
    if ":duration" not in fields:
        raise s.error(node, f"durative action '{name}' has no :duration")
    duration = _duration(s, fields[":duration"], variables)
    cond = s.condition(fields.get(":condition", empty), variables, durative=True)
    return ast.DurativeAction(name, tuple(params), duration, cond, effects, node.line)


def _duration(s: _Scope, node, variables, when: str = "start") -> tuple[ast.DurationConstraint, ...]:
    node = s.slist(node, "a duration constraint")
    if not node:
        return ()
    op = s.head(node)
    if op == "and":
        out: list[ast.DurationConstraint] = []
        for part in node[1:]:
            out += _duration(s, part, variables, when)
        return tuple(out)
    if op == "at":
        if len(node) != 3 or not isinstance(node[1], Token) or node[1].text not in ("start", "end"):
            raise s.error(node, "expected (at start DURATION-CONSTRAINT) or (at end ...)")
        return _duration(s, node[2], variables, node[1].text)
    if op not in ("=", "<=", ">=") or len(node) != 3:
        raise s.error(node, "expected (= ?duration E), (<= ?duration E) or (>= ?duration E)")
    if s.word(node[1], "?duration") != "?duration":
        raise s.error(node[1], "a duration constraint must start with ?duration")
    bound = s.expr(node[2], variables, durative=True)
    if _reads_duration(bound):  # a bound that moves with the duration bounds nothing
        raise s.error(node[2], "a duration constraint's bound cannot use ?duration")
    return (ast.DurationConstraint(op, bound, when),)


def _reads_duration(e: ast.NumExpr) -> bool:
    if isinstance(e, ast.DurationVar):
        return True
    if isinstance(e, ast.BinaryOp):
        return _reads_duration(e.left) or _reads_duration(e.right)
    return isinstance(e, ast.Negate) and _reads_duration(e.expr)


def parse_problem(text: str, source: str = "<problem>", domain: ast.Domain | None = None) -> ast.Problem:
    """Parse a PDDL problem; with ``domain`` also check names, arities and types against it."""
    r = _Reader(source)
    top = read_sexpr(text, source)
    name, sections = r.sections(top, "problem")
    domain_name = ""
    objects: list[ast.TypedName] = []
    init_nodes: list = []
    goal_node = None
    metric_node = None
    reqs: tuple[str, ...] = ()
    for sec in sections:
        key = r.head(sec)
        if key == ":domain":
            domain_name = r.word(sec[1], "a domain name") if len(sec) == 2 else ""
            if domain and domain_name != domain.name:
                raise r.error(sec, f"problem is for domain '{domain_name}', not '{domain.name}'")
        elif key == ":objects":
            objects += r.typed_list(sec[1:], allow_vars=False)
        elif key == ":init":
            init_nodes = list(sec[1:])
        elif key == ":goal":
            if len(sec) != 2:
                raise r.error(sec, "expected (:goal CONDITION)")
            goal_node = sec[1]
        elif key == ":metric":
            metric_node = sec
        elif key == ":requirements":
            reqs = _requirements(r, sec)
        elif key == ":constraints":
            raise r.error(sec, "unsupported feature: state trajectory constraints (:constraints)")
        else:
            raise r.error(sec, f"unknown or unsupported problem section '{key}'")
    if goal_node is None:
        raise r.error(top, "problem has no :goal")
    if domain is not None:
        consts = {c.name: c.types for c in domain.constants} | {o.name: o.types for o in objects}
        preds = dict(domain.predicates) | {"=": (ast.TypedName("?a"), ast.TypedName("?b"))}
        scope = _Scope(source, preds, domain.functions, consts, domain.types)
        scope.check_types(top, objects)
    else:
        scope = _LooseScope(source)
    atoms: list[ast.Atom] = []
    fluents: dict[ast.FluentRef, float] = {}
    tils: list[ast.TimedLiteral] = []
    for item in init_nodes:
        item = r.slist(item, "an initial fact")
        op = r.head(item)
        if op == "=":
            if len(item) != 3:
                raise r.error(item, "expected (= (FLUENT ...) NUMBER)")
            f = scope.expr(item[1], {})
            if not isinstance(f, ast.FluentRef):
                raise r.error(item, "expected (= (FLUENT ...) NUMBER)")
            value = r.word(item[2], "a number")
            if not NUMBER.match(value):
                raise r.error(item[2], f"expected a number, found '{value}'")
            fluents[f] = float(value)
        elif op == "at" and len(item) == 3 and isinstance(item[1], Token) and NUMBER.match(item[1].text):
            lit = r.slist(item[2], "a literal")
            positive = r.head(lit) != "not"
            if not positive:
                if len(lit) != 2:
                    raise r.error(lit, "'not' takes one argument")
                lit = r.slist(lit[1], "an atom")
            if r.head(lit) == "=":
                raise r.error(item, "unsupported feature: timed initial fluents ('(at TIME (= ...))')")
            when = float(item[1].text)
            if when < 0:
                raise r.error(item[1], f"a timed literal's time must not be negative, found {item[1].text}")
            tils.append(ast.TimedLiteral(when, scope.atom(lit, {}), positive))
        elif op == "not":
            continue  # closed world: negative initial facts say nothing new
        else:
            atoms.append(scope.atom(item, {}))
    goal = scope.condition(goal_node, {})
    metric = None
    if metric_node is not None:
        if len(metric_node) != 3 or r.word(metric_node[1], "minimize/maximize") not in ("minimize", "maximize"):
            raise r.error(metric_node, "expected (:metric minimize|maximize EXPR)")
        metric = ast.Metric(metric_node[1].text, scope.expr(metric_node[2], {}))
    return ast.Problem(name, domain_name, tuple(objects), tuple(atoms), fluents, goal, metric, source, reqs,
                       tuple(tils))


class _LooseScope(_Scope):
    """Problem parsing without a domain: names cannot be checked, shapes still are."""

    def __init__(self, source: str):
        super().__init__(source, {}, {}, {}, {"object": ()})

    def term(self, node, variables) -> str:
        return self.word(node, "a term")

    def atom(self, node, variables) -> ast.Atom:
        return ast.Atom(self.head(node), tuple(self.term(t, variables) for t in node[1:]))

    def expr(self, node, variables, durative: bool = False):
        if isinstance(node, SList) and node and isinstance(node[0], Token) and \
                node[0].text not in ("+", "-", "*", "/", "total-time"):
            return ast.FluentRef(node[0].text, tuple(self.term(t, variables) for t in node[1:]))
        if isinstance(node, Token) and not NUMBER.match(node.text):
            return ast.FluentRef(node.text, ())
        return super().expr(node, variables, durative)

    def _is_numeric(self, node) -> bool:
        return isinstance(node, SList) or bool(NUMBER.match(node.text))
