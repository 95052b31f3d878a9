"""Text the figures can draw: vehicle ids (a fleet file's ``[[vehicles]] id`` is any string) made
safe for matplotlib's text.

matplotlib ships no font with emoji (its fonts are DejaVu, STIX, Computer Modern and Last Resort,
``matplotlib/mpl-data/fonts/ttf``); a character DejaVu Sans lacks was drawn as a box and warned
"Glyph ... missing from font(s) DejaVu Sans" on the user's terminal. Such a character is written as
its Unicode name instead (``v🚁1`` -> ``v<helicopter>1``), and a ``$`` is escaped, which would
otherwise start matplotlib's mathtext.
"""

from __future__ import annotations

import unicodedata
from functools import cache
from pathlib import Path

import matplotlib
from matplotlib.ft2font import FT2Font

__all__ = ["drawable_text"]

_FONT = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"  # rcParams' default sans


@cache
def _drawable_codes() -> frozenset[int]:
    return frozenset(FT2Font(str(_FONT)).get_charmap())


def _drawable_char(ch: str) -> str:
    if ch == "$":
        return r"\$"
    if ord(ch) in _drawable_codes() or ch.isspace():
        return ch
    if unicodedata.category(ch) in ("Mn", "Me", "Cf"):  # a variation selector, a joiner: nothing to draw
        return ""
    name = unicodedata.name(ch, f"U+{ord(ch):04X}")
    return f"<{name.lower()}>"


def drawable_text(text: str) -> str:
    """``text`` with each character DejaVu Sans cannot draw written as its Unicode name, ``$`` escaped."""
    return "".join(_drawable_char(ch) for ch in text)
