"""The command line interface (see :mod:`skyquery.cli.app`)."""
