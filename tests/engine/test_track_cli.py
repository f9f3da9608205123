"""``skyquery track --mot``: stdout, --out folders and one-line errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np


def test_track_one_file_to_stdout(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """Two boxes give ids 2, 1 in every frame; frames 1 and 2 are as computed by hand."""
    code, out, _ = cli("track", "--mot", test_data / "mot_two_boxes_det.txt")
    assert code == 0
    lines = out.splitlines()
    assert len(lines) == 12
    # Frame 2's centres move by 10011/10012 of the 1 px step: 0.9999 -> "1.00".
    assert lines[:4] == [
        "1,2,100.00,50.00,20.00,10.00,1,-1,-1,-1",
        "1,1,0.00,0.00,10.00,20.00,1,-1,-1,-1",
        "2,2,100.00,51.00,20.00,10.00,1,-1,-1,-1",
        "2,1,1.00,0.00,10.00,20.00,1,-1,-1,-1",
    ]
    rows = np.array([ln.split(",")[:6] for ln in lines], dtype=float)
    assert rows[:, 1].tolist() == [2, 1] * 6
    np.testing.assert_allclose(rows[1::2, 2], np.arange(6), atol=0.06)
    np.testing.assert_allclose(rows[0::2, 3], 50 + np.arange(6), atol=0.06)


def test_track_many_files_to_out_dir(cli, test_data: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Each file goes to OUT/<sequence>.txt, ids from 1 in each, same rows as stdout."""
    src = test_data / "mot_two_boxes_det.txt"
    a = tmp_path / "in" / "SEQ-A" / "det" / "det.txt"
    b = tmp_path / "in" / "det" / "SEQ-B" / "det.txt"
    for p in (a, b):
        p.parent.mkdir(parents=True)
        shutil.copy(src, p)
    _, single, _ = cli("track", "--mot", src)
    code, out, err = cli("track", "--mot", a, b, "--out", tmp_path / "out")
    assert code == 0, err
    assert out == ""
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["SEQ-A.txt", "SEQ-B.txt"]
    assert (tmp_path / "out" / "SEQ-A.txt").read_text() == single
    assert (tmp_path / "out" / "SEQ-B.txt").read_text() == single


def test_track_params_change_the_output(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """--min-hits and --iou-threshold reach the tracker (hand-counted rows and ids)."""
    code, out, _ = cli("track", "--mot", test_data / "mot_two_boxes_det.txt", "--min-hits", "10")
    assert code == 0
    # Six frames, all within the first min_hits frames, so all 12 rows still show.
    assert len(out.splitlines()) == 12
    code, out, _ = cli(
        "track", "--mot", test_data / "mot_two_boxes_det.txt", "--iou-threshold", "1"
    )
    # With threshold 1 nothing can match: every frame starts new tracks, shown in frames 1..3.
    ids = [int(ln.split(",")[1]) for ln in out.splitlines()]
    assert ids == [2, 1, 4, 3, 6, 5]


def test_track_bad_file_is_one_error_line(cli, test_data: Path) -> None:  # type: ignore[no-untyped-def]
    """A malformed row exits 2 with one line naming the file and line."""
    code, out, err = cli("track", "--mot", test_data / "mot_not_a_number.txt")
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1
    assert err.startswith("error: ") and "mot_not_a_number.txt:3:" in err


def test_track_usage_errors(cli, test_data: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """Two files without --out, a bad parameter, or no --mot are user errors (exit 2)."""
    f = test_data / "mot_two_boxes_det.txt"
    code, _, err = cli("track", "--mot", f, f)
    assert (code, err.strip()) == (2, "error: expected one detection file without --out DIR, got 2")
    code, _, err = cli("track", "--mot", f, "--iou-threshold", "2")
    assert code == 2 and "iou_threshold must be a number in [0, 1], got 2.0" in err
    code, _, err = cli("track", f)
    assert code == 2 and "expected --mot" in err
    code, _, err = cli("track", "--mot", f, f, "--out", tmp_path)
    assert code == 2 and "expected one file per sequence" in err


def test_track_help_has_an_example(cli) -> None:  # type: ignore[no-untyped-def]
    """The command's help carries an Example: block."""
    code, out, _ = cli("track", "--help")
    assert code == 0 and "Example:" in out and "skyquery track --mot" in out
