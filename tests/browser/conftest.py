"""Fixtures of the browser tests: filled in with the server (see test_ui.py)."""
