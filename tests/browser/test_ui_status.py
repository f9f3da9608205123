"""The status panel follows job events: progress while a job runs, its end state after."""

from __future__ import annotations

import time
from typing import Any

import pytest
from _ui import Ui, ws_library


def job(state: str, done: int, total: int) -> dict[str, Any]:
    """A ``Job`` of docs/api.md, as the job queue publishes it."""
    finished = state in ("done", "failed", "cancelled")
    return {"id": "jx1", "kind": "run", "program": "elsewhere", "state": state,
            "done": done, "total": total, "progress": done / total,
            "created_t": time.time(), "started_t": time.time(),
            "finished_t": time.time() if finished else None, "error": None,
            "result": None}  # fmt: skip


def test_job_progress_then_done(ui: Ui) -> None:
    """A running job 2 of 5 flights in shows a 40 % bar and a cancel button; when it is done
    the bar is full, the badge says 'done' and the cancel button is gone."""
    if ws_library() is None:
        pytest.skip("uvicorn has no WebSocket library: job events cannot reach the page")
    page = ui.page
    ui.open()
    page.wait_for_selector("#live[data-state='live']")
    ui.server.hub.publish_job(job("running", 2, 5))
    li = page.locator("#jobs li[data-job='jx1']")
    li.wait_for()
    assert li.get_attribute("data-state") == "running"
    assert li.locator("progress").get_attribute("value") == "40"
    assert "2/5 flights" in li.inner_text() and li.locator(".cancel").count() == 1
    ui.server.hub.publish_job(job("done", 5, 5))
    page.wait_for_selector("#jobs li[data-job='jx1'][data-state='done']")
    assert li.locator("progress").get_attribute("value") == "100"
    assert li.locator(".badge").inner_text() == "done" and li.locator(".cancel").count() == 0
    assert ui.unexpected_console_errors() == []
