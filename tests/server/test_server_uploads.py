"""Flight uploads: streamed to disk, ingested, listed with thumbnails; 413 leaves nothing."""

from __future__ import annotations

import io
import shutil
import tarfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from _server_fixtures import AUTH
from PIL import Image

T0 = 1700000000.0
TEST_DATA = Path(__file__).resolve().parents[1] / "data"


def _telemetry_csv() -> bytes:
    rows = ["t,lon,lat,alt_m,yaw_deg"]
    rows += [f"{T0 + 0.2 * k:.1f},8.68,{50.11 + 1e-5 * k:.5f},60.0,0.0" for k in range(11)]
    return ("\n".join(rows) + "\n").encode()


def _entries(client) -> list[str]:  # type: ignore[no-untyped-def]
    d = client.app.state.server.uploads_dir
    return sorted(p.name for p in d.iterdir()) if d.exists() else []


def _multipart(boundary: str, parts: list[tuple[str, str | None, bytes]]) -> bytes:
    out = b""
    for name, filename, data in parts:
        disp = f'form-data; name="{name}"' + (f'; filename="{filename}"' if filename else "")
        out += f"--{boundary}\r\nContent-Disposition: {disp}\r\n\r\n".encode() + data + b"\r\n"
    return out + f"--{boundary}--\r\n".encode()


def test_bare_video_upload_is_ingested_and_listed_with_a_thumbnail(client, video: Path) -> None:  # type: ignore[no-untyped-def]
    """video + telemetry becomes flight 'clip' (its stem); the thumbnail is the middle frame."""
    files = {
        "video": ("clip.mp4", video.read_bytes(), "video/mp4"),
        "telemetry": ("clip.csv", _telemetry_csv(), "text/csv"),
    }
    r = client.post(
        "/api/flights", files=files, data={"drone": "mavic", "region": "park"}, headers=AUTH
    )
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["status"] == "stored" and body["warnings"] == []
    f = body["flight"]
    assert (f["id"], f["drone"], f["region"], f["frame_count"], f["fps"]) == (
        "clip",
        "mavic",
        "park",
        20,
        10.0,
    )
    assert f["start_t"] == T0 and f["aligned_frames"] == 0
    assert [x["id"] for x in client.get("/api/flights").json()["flights"]] == [
        "clip",
        "f0",
        "f1",
    ]  # by start, then id
    png = client.get(f["thumbnail_url"])
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    img = np.asarray(Image.open(io.BytesIO(png.content)))
    assert img.shape == (48, 64, 3)
    assert abs(float(img.mean()) - 100.0) < 4.0  # frame 10 of 20 is grey 100
    track = client.get(f["track_url"]).json()
    (line,) = track["features"]
    assert (
        line["geometry"]["coordinates"][0] == [8.68, 50.11] and line["properties"]["samples"] == 11
    )
    # The same upload again is stored once; its second copy is not kept.
    again = client.post(
        "/api/flights", files=files, data={"drone": "mavic", "region": "park"}, headers=AUTH
    )
    assert again.status_code == 201 and again.json()["status"] == "already stored"
    assert len([e for e in _entries(client) if e.startswith("u-")]) == 1


def test_flight_directory_archive_is_ingested(client, video: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A tar.gz of a flight directory (flight.json, video, telemetry) is stored under its id."""
    d = tmp_path / "flightdir_basic"
    shutil.copytree(TEST_DATA / "flightdir_basic", d)
    shutil.copy(video, d / "video.mp4")
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        tar.add(d, arcname="flightdir_basic")
    r = client.post("/api/flights", files={"archive": ("f.tar.gz", buf.getvalue())}, headers=AUTH)
    assert r.status_code == 201, r.text
    f = r.json()["flight"]
    assert (f["id"], f["drone"], f["region"], f["frame_count"]) == (
        "flightdir_basic",
        "sim-1",
        "demo",
        20,
    )
    (entry,) = _entries(client)
    kept = client.app.state.server.uploads_dir / entry / "flight" / "flightdir_basic"
    assert sorted(p.name for p in kept.iterdir()) == ["flight.json", "telemetry.csv", "video.mp4"]
    assert client.get("/api/regions/demo").json()["region"]["anchor_lon"] == 8.68


def test_oversized_upload_is_413_and_leaves_nothing(client, video: Path) -> None:  # type: ignore[no-untyped-def]
    """Over the limit (2 MB here) by Content-Length or by a chunked stream: 413, no file left."""
    big = b"\0" * 2_100_000
    r = client.post(
        "/api/flights",
        files={"video": ("v.mp4", big), "telemetry": ("t.csv", b"t\n")},
        headers=AUTH,
    )
    assert r.status_code == 413 and r.json()["status"] == 413
    assert "at most 2000000 bytes" in r.json()["error"]
    boundary = "sqbound"
    body = _multipart(boundary, [("video", "v.mp4", big), ("telemetry", "t.csv", b"t\n")])

    def chunks() -> Iterator[bytes]:
        for k in range(0, len(body), 65536):
            yield body[k : k + 65536]

    r = client.post(
        "/api/flights",
        content=chunks(),
        headers={**AUTH, "content-type": f"multipart/form-data; boundary={boundary}"},
    )
    assert r.status_code == 413
    assert _entries(client) == []
    assert [x["id"] for x in client.get("/api/flights").json()["flights"]] == ["f0", "f1"]


def test_archive_escaping_its_folder_is_refused_and_leaves_nothing(client, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A tar member ../../etc/passwd or a link out is 422; an absolute name stays inside."""
    cases = [
        ("../../etc/passwd", tarfile.REGTYPE, "expected archive members inside the flight folder"),
        ("link", tarfile.SYMTYPE, "expected archive members inside the flight folder"),
        ("/etc/passwd", tarfile.REGTYPE, "expected an archive with flight.json at its top"),
    ]
    for member, kind, message in cases:
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w") as tar:
            info = tarfile.TarInfo(member)
            info.type = kind
            if kind == tarfile.SYMTYPE:
                info.linkname = "/etc/passwd"
                tar.addfile(info)
            else:
                info.size = 4
                tar.addfile(info, io.BytesIO(b"root"))
        r = client.post("/api/flights", files={"archive": ("a.tar", buf.getvalue())}, headers=AUTH)
        assert r.status_code == 422, r.text
        assert r.json()["error"].startswith(message), r.json()
    assert _entries(client) == []
    assert not (tmp_path / "etc").exists()


def test_bad_forms_are_422_and_leave_nothing(client, video: Path) -> None:  # type: ignore[no-untyped-def]
    """No telemetry, an unknown field, text as a file field, a non-multipart body, a bad number."""
    v = ("v.mp4", video.read_bytes())
    cases = [
        ({"video": v}, {}, "got no 'telemetry'"),
        ({"video": v, "telemetry": ("t.csv", _telemetry_csv())}, {"colour": "red"}, "got 'colour'"),
        (
            {"video": v, "telemetry": ("t.csv", _telemetry_csv())},
            {"fov_x_deg": "wide"},
            "got 'wide'",
        ),
        (
            {"video": v, "telemetry": ("t.csv", _telemetry_csv())},
            {"flight_id": "../x"},
            "flight name",
        ),
        ({"video": ("v.mp4", b"not a video"), "telemetry": ("t.csv", _telemetry_csv())}, {}, ""),
    ]
    for files, data, message in cases:
        r = client.post("/api/flights", files=files, data=data, headers=AUTH)
        assert r.status_code == 422, (data, r.text)
        assert message in r.json()["error"]
    r = client.post("/api/flights", json={"video": "x"}, headers=AUTH)
    assert r.status_code == 422 and "multipart/form-data" in r.json()["error"]
    assert _entries(client) == []


def test_unauthenticated_upload_writes_nothing(client, video: Path) -> None:  # type: ignore[no-untyped-def]
    """Without the token the body is never read: 401 and no folder."""
    files = {"video": ("clip.mp4", video.read_bytes()), "telemetry": ("clip.csv", _telemetry_csv())}
    assert client.post("/api/flights", files=files).status_code == 401
    assert _entries(client) == []


def test_client_file_names_never_leave_the_upload_folder(client, video: Path) -> None:  # type: ignore[no-untyped-def]
    """A file name like ../../etc/passwd.mp4 is saved in the flight's folder under a safe name."""
    files = {
        "video": ("../../etc/passwd.mp4", video.read_bytes()),
        "telemetry": ("..\\..\\t.csv", _telemetry_csv()),
    }
    r = client.post("/api/flights", files=files, data={"flight_id": "safe"}, headers=AUTH)
    assert r.status_code == 201, r.text
    (entry,) = _entries(client)
    folder = client.app.state.server.uploads_dir / entry
    assert sorted(p.name for p in folder.iterdir()) == ["passwd.mp4", "t.csv"]
