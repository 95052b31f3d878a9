"""Every key of the fleet file is spelled out where a user reads the defaults: ``configs/sim.toml``
(what ``--sim`` flies, by its own words) and the README's fleet-file block. A key whose default
is decided at run time (NaN in ``config/schema.py``: a preset's, or the GNSS model's) is listed
commented, ``# key = value``. Every value written is the default."""

import dataclasses
import math
import re
import tomllib
from pathlib import Path

import pytest

from fleetctl.config import default_config
from fleetctl.config.schema import FleetConfig

REPO = Path(__file__).resolve().parent.parent
SECTIONS = [f.name for f in dataclasses.fields(FleetConfig) if f.name not in ("vehicles", "source")]


def _readme_block() -> str:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    start = text.index("```toml\n[mission]") + len("```toml\n")
    return text[start:text.index("```", start)]


DOCUMENTS = {"configs/sim.toml": (REPO / "configs" / "sim.toml").read_text(encoding="utf-8"),
             "README.md": _readme_block()}


def _listed_keys(text: str) -> dict[str, set[str]]:
    """Per [section]: the keys written, set or commented (``# key = ...``)."""
    keys: dict[str, set[str]] = {}
    section = None
    for line in text.splitlines():
        header = re.match(r"^\s*\[{1,2}([a-z_]+)\]{1,2}", line)
        if header:
            section = header[1]
            keys.setdefault(section, set())
        elif section is not None and (key := re.match(r"^\s*#?\s*([a-z][a-z0-9_]*)\s*=", line)):
            keys[section].add(key[1])
    return keys


@pytest.mark.parametrize("document", DOCUMENTS)
def test_every_key_of_every_section_is_listed(document):
    listed = _listed_keys(DOCUMENTS[document])
    defaults = default_config()
    missing = {s: sorted({f.name for f in dataclasses.fields(getattr(defaults, s))} - listed.get(s, set()))
               for s in SECTIONS}
    assert not {s: k for s, k in missing.items() if k}, f"{document} does not list these keys"


@pytest.mark.parametrize("document", DOCUMENTS)
def test_every_value_written_is_the_default(document):
    written = tomllib.loads(DOCUMENTS[document])
    defaults = default_config()
    wrong = []
    for section in SECTIONS:
        for key, value in written.get(section, {}).items():
            default = getattr(getattr(defaults, section), key)
            default = list(default) if isinstance(default, tuple) else default
            if isinstance(default, float) and math.isnan(default):
                wrong.append(f"[{section}] {key}: its default is decided at run time; list it commented")
            elif value != default:
                wrong.append(f"[{section}] {key} = {value!r}, the default is {default!r}")
    assert not wrong, f"{document}: " + "; ".join(wrong)
