"""bench/RESULTS.md's marked blocks (the campaigns, PX4's model, the docs' history) survive a
rewrite of the file by ``python -m bench all``, which does not regenerate them."""

from pathlib import Path

from bench.results_blocks import keep_marked_blocks, marked_blocks

RESULTS = Path(__file__).resolve().parent.parent / "bench" / "RESULTS.md"


def test_a_rewrite_keeps_every_block_it_does_not_write():
    old = RESULTS.read_text(encoding="utf-8")
    names = [name for name, _ in marked_blocks(old)]
    assert {"chaos-sim", "chaos-emulator", "chaos-px4", "docs-history", "px4-model"} <= set(names)
    new = "# Benchmarks: speed and scale\n\nthe run's own sections\n"
    kept = keep_marked_blocks(new, old)
    assert kept.startswith(new.rstrip())
    assert [name for name, _ in marked_blocks(kept)] == names
    assert all(block in kept for _, block in marked_blocks(old))


def test_a_block_the_rewrite_writes_is_its_new_one():
    old = "<!-- a: x -->\nold a\n<!-- /a -->\n\n<!-- b: y -->\nb\n<!-- /b -->\n"
    kept = keep_marked_blocks("<!-- a: x -->\nnew a\n<!-- /a -->\n", old)
    assert "new a" in kept and "old a" not in kept and "\nb\n" in kept
