"""Marked blocks of ``docs/results.md``: the sections that a bench other than the one rewriting
the file owns, kept as they are when it rewrites the rest.

A block starts with ``<!-- NAME: anything -->`` or ``<!-- NAME:begin -->`` and ends with
``<!-- /NAME -->`` or ``<!-- NAME:end -->`` (NAME: letters, digits, ``-`` and ``_``), for
example ``<!-- any-N: python -m bench.formations -->`` ... ``<!-- /any-N -->`` and
``<!-- tracking-laws:begin -->`` ... ``<!-- tracking-laws:end -->``. A block may hold blocks of
its own (the any-N block holds ``any-N-emulated``); :func:`marked_blocks` lists the outermost.
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["keep_marked_blocks", "marked_blocks", "put_inside", "replace_block", "write_block"]

_BLOCK = re.compile(r"<!-- (?P<name>[\w-]+)(?::[^>]*?)? -->.*?<!-- (?:/(?P=name)|(?P=name):end) -->", re.S)


def marked_blocks(text: str) -> list[tuple[str, str]]:
    """(name, the block's text from its first marker to its last) of every outermost block."""
    return [(m.group("name"), m.group(0)) for m in _BLOCK.finditer(text)]


def _split(block: str) -> tuple[str, str, str]:
    """(first marker, body, last marker) of a block."""
    first, body = block.split("-->", 1)
    cut = body.rindex("<!--")
    return first + "-->", body[:cut], body[cut:]


def keep_marked_blocks(new: str, old: str) -> str:
    """``new`` with every block of ``old`` that ``new`` does not have (by name) appended, in order."""
    have = {name for name, _ in marked_blocks(new)}
    kept = [block for name, block in marked_blocks(old) if name not in have]
    return new if not kept else new.rstrip() + "\n\n" + "\n\n".join(kept) + "\n"


def put_inside(outer: str, block: str) -> str:
    """The block ``outer`` with ``block`` in place of its inner block of that name (else at its end)."""
    first, body, last = _split(outer)
    name = marked_blocks(block)[0][0]
    old = dict(marked_blocks(body))
    if name in old:
        return first + body.replace(old[name], block.strip(), 1) + last
    return first + body.rstrip() + "\n\n" + block.strip() + "\n" + last


def replace_block(text: str, block: str) -> str:
    """``text`` with its block of ``block``'s name replaced by ``block`` (appended if absent); the
    inner blocks of the old one that ``block`` lacks are carried over into it."""
    name = marked_blocks(block)[0][0]
    block = block.strip()
    for other, old in marked_blocks(text):
        if other == name:
            have = {n for n, _ in marked_blocks(_split(block)[1])}
            for inner_name, inner in marked_blocks(_split(old)[1]):
                if inner_name not in have:
                    block = put_inside(block, inner)
            return text.replace(old, block, 1)
    return text.rstrip() + "\n\n" + block + "\n"


def write_block(path: Path, block: str, inside: str | None = None) -> None:
    """Write ``block`` into the file ``path``: in place of its block of that name, or with
    ``inside`` into the file's block of that name; every other block stays as it was."""
    text = path.read_text(encoding="utf-8") if path.exists() else ""
    if inside is not None:
        outer = dict(marked_blocks(text)).get(inside)
        if outer is None:
            raise SystemExit(f"{path}: no {inside} block to put the {marked_blocks(block)[0][0]} block in")
        block = put_inside(outer, block)
    path.write_text(replace_block(text, block), encoding="utf-8")
