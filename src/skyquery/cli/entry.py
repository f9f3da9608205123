"""The console script: import the CLI, then run it, with Ctrl-C handled in both steps.

Importing :mod:`skyquery.cli.app` loads typer and every command module, which takes a
noticeable moment; a Ctrl-C in that moment would otherwise print a traceback from deep
inside an import. This module imports nothing heavy itself.
"""

from __future__ import annotations

import sys


def main() -> None:
    """``skyquery``: exit with the CLI's code; 130 and one line when interrupted."""
    try:
        from skyquery.cli.app import main as cli_main
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted (Ctrl-C)\n")
        sys.exit(130)
    cli_main()


if __name__ == "__main__":  # pragma: no cover
    main()
