"""Command line: ``aphi run``, ``aphi reproduce``, ``aphi sweep``, ``aphi design``,
``aphi config show``, ``aphi list``.

Exit codes: 0 done; 1 the work ran but failed (a simulation diverged, no sweep sample
succeeded, the system refused a write: disk full, quota, read-only file system, out of
memory; the message names the path and the free space, the output folder is left as it
was); 2 bad input (configuration, experiment name, output folder, sweep or design spec),
always reported before any work starts, with a message naming the field and the reason; 130
interrupted (Ctrl-C): an interrupted run leaves its output folder as it was, an interrupted
sweep keeps its finished chunks for ``--resume``.
"""

from __future__ import annotations

# the commands register themselves on the app when their modules are imported
from aphi.cli import commands, config_commands, design_command  # noqa: F401
from aphi.cli.common import app

__all__ = ["app", "main"]


def main() -> None:
    app()
