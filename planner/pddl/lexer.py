"""Tokens and s-expressions with positions, so every error can say file:line:column."""

from __future__ import annotations

from dataclasses import dataclass


class PDDLError(Exception):
    """Bad PDDL input; ``str()`` is ``source:line:column: message``."""

    def __init__(self, source: str, line: int, column: int, message: str):
        self.source, self.line, self.column, self.message = source, line, column, message
        super().__init__(f"{source}:{line}:{column}: {message}")


@dataclass(frozen=True)
class Token:
    text: str  # lower-cased
    line: int
    column: int


class SList(list):
    """A parenthesised list of Tokens and SLists, remembering where it opened."""

    def __init__(self, items, line: int, column: int):
        super().__init__(items)
        self.line, self.column = line, column


def tokenize(text: str, source: str) -> list[Token]:
    tokens: list[Token] = []
    i, line, col, n = 0, 1, 1, len(text)
    while i < n:
        c = text[i]
        if c == "\n":
            i, line, col = i + 1, line + 1, 1
        elif c.isspace():
            i, col = i + 1, col + 1
        elif c == ";":
            while i < n and text[i] != "\n":
                i += 1
        elif c in "()":
            tokens.append(Token(c, line, col))
            i, col = i + 1, col + 1
        else:
            j = i
            while j < n and not text[j].isspace() and text[j] not in "();":
                j += 1
            tokens.append(Token(text[i:j].lower(), line, col))
            col += j - i
            i = j
    return tokens


def read_sexpr(text: str, source: str) -> SList:
    """The single top-level s-expression of ``text``."""
    tokens = tokenize(text, source)
    if not tokens:
        raise PDDLError(source, 1, 1, "empty file")
    stack: list[SList] = []
    top: SList | None = None
    for tok in tokens:
        if tok.text == "(":
            stack.append(SList([], tok.line, tok.column))
        elif tok.text == ")":
            if not stack:
                raise PDDLError(source, tok.line, tok.column, "unbalanced ')'")
            done = stack.pop()
            if stack:
                stack[-1].append(done)
            elif top is None:
                top = done
            else:
                raise PDDLError(source, done.line, done.column, "text after the definition")
        elif not stack:
            raise PDDLError(source, tok.line, tok.column, f"unexpected '{tok.text}' outside '(...)'")
        else:
            stack[-1].append(tok)
    if stack:
        s = stack[-1]
        raise PDDLError(source, s.line, s.column, "'(' is never closed")
    assert top is not None
    return top
