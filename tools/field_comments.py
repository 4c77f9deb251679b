"""The comments written beside a class's fields, read from its source.

The parameter dataclasses and the message schemas document each field with a trailing comment
(continued on comment-only lines below it); the generated docs show those comments, so the
code stays the one place where a key is explained.
"""
from __future__ import annotations

import ast
import inspect
import io
import textwrap
import tokenize


def field_comments(cls) -> dict[str, str]:
    """Field name -> its trailing comment (with continuation lines joined), or else the comment
    right above it, for every annotated field of `cls` that has one."""
    source = textwrap.dedent(inspect.getsource(cls))
    lines = source.splitlines()
    comments: dict[int, str] = {}            # line number (1-based) -> comment text
    code_lines: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string[1:].strip()
        elif tok.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
                              tokenize.ENDMARKER):
            code_lines.update(range(tok.start[0], tok.end[0] + 1))
    body = ast.parse(source).body[0].body
    out = {}
    used: set[int] = set()                 # continuation lines, already a field's comment
    for node in body:
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            continue
        # without a trailing comment: the comment-only lines right above the field, unless
        # they are a section heading (`# --- obstacles ---`)
        preceding, n = [], node.lineno - 1
        while n in comments and n not in code_lines and n not in used:
            preceding.insert(0, comments[n])
            n -= 1
        if any(c.startswith("---") for c in preceding):
            preceding = []
        parts = []
        end = node.end_lineno
        if end in comments:
            parts.append(comments[end])
            indent = len(lines[end - 1]) - len(lines[end - 1].lstrip())
            n = end + 1
            # continuation: comment-only lines indented deeper than the field itself
            while n in comments and n not in code_lines and \
                    len(lines[n - 1]) - len(lines[n - 1].lstrip()) > indent:
                parts.append(comments[n])
                used.add(n)
                n += 1
        elif preceding:
            parts = preceding
        if parts:
            out[node.target.id] = " ".join(parts)
        preceding = []
    return out
