"""The server tests' fixtures (defined in ``_server_fixtures``, beside this file)."""

import sys
from pathlib import Path

# A conftest is imported before its folder is on the path; the test modules import the
# same helpers by name.
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _server_fixtures import client, store, store_template, video

__all__ = ["client", "store", "store_template", "video"]
