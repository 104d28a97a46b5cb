"""``python -m aphi.cli``: the same as the ``aphi`` command."""

from aphi.cli import main

main()
