"""The help as an operator reads it: every command in the README's table, every option explained,
and off a terminal (a pipe, a file) no line wrapped narrower than its text."""

import os
import re
import subprocess
import sys
from pathlib import Path

from typer.main import get_command
from typer.testing import CliRunner

from fleetctl.cli import HELP_MIN_WIDTH, app, help_width

REPO = Path(__file__).resolve().parent.parent
PX4_DEFAULT = "PX4 SITL build folder (bin/px4 and etc/). [default: ($FLEETCTL_PX4_SITL, else ../shared/px4-sitl)]"


def _command_paths() -> set[str]:
    """Every command ``fleetctl --help`` lists, sub-commands as ``config check``."""
    root = get_command(app)
    paths = set()
    for name, command in root.commands.items():  # type: ignore[attr-defined]
        subs = getattr(command, "commands", None)
        paths |= {f"{name} {sub}" for sub in subs} if subs else {name}
    return paths


def test_the_readme_command_table_has_every_command() -> None:
    rows = [line for line in (REPO / "README.md").read_text(encoding="utf-8").splitlines()
            if line.startswith("| `fleetctl ")]
    written = [row[len("| `fleetctl "):].split("`")[0] for row in rows]  # "goto LAT LON", "params apply -c F"
    missing = {p for p in _command_paths() if not any(re.match(re.escape(p) + r"( |$)", w) for w in written)}
    assert "params apply" in _command_paths() and not missing, f"not in README.md's command table: {missing}"


def test_params_apply_says_what_yes_does() -> None:
    result = CliRunner().invoke(app, ["params", "apply", "--help"], prog_name="fleetctl")
    flat = " ".join(result.output.replace("│", " ").split())
    assert result.exit_code == 0
    assert "--yes -y Set the parameters without asking (else a typed 'apply')." in flat


def _help_through_a_pipe(*args: str, columns: str | None = None) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "TERMINAL_WIDTH", "LINES")}
    if columns is not None:
        env["COLUMNS"] = columns
    env["PYTHONPATH"] = str(REPO)
    done = subprocess.run([sys.executable, "-m", "fleetctl", *args, "--help"], capture_output=True, text=True,
                          cwd=REPO, env=env, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()


def test_sitl_help_through_a_pipe_is_as_wide_as_its_longest_line() -> None:
    lines = _help_through_a_pipe("sitl")
    (row,) = [line for line in lines if "--px4 " in line]
    assert row.rstrip(" │").endswith(PX4_DEFAULT)
    assert max(len(line) for line in lines) == len(row.rstrip(" │")) + 2


def test_columns_still_sets_the_help_width() -> None:
    lines = _help_through_a_pipe("sitl", columns="80")
    assert max(len(line) for line in lines) == 80
    assert not any(PX4_DEFAULT in line for line in lines)  # wrapped, as asked


def test_the_help_width_is_the_longest_line_and_the_panel_edge() -> None:
    assert help_width("│ short   │\n╰──────╯") == HELP_MIN_WIDTH
    assert help_width("│ " + "x" * 100 + "      │") == 104
