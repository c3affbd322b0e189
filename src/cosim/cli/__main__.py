"""``python -m cosim.cli``: the ``cosim`` command."""

from cosim.cli.main import console_main

console_main()
