"""`srcp download`: ExORL archives fetched from a local HTTP server (no test touches the
internet): resume, atomicity, partial unpacking, clear errors, the CLI."""

from __future__ import annotations

import hashlib
import io
import json
import re
import socket
import threading
import zipfile
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from srcp_gym.datasets import download as dl
from srcp_gym.datasets import load_dataset, write_episode
from srcp_gym.datasets.download import CorruptArchiveError, DownloadError, download
from srcp_sb3.cli import main

INDICES = (0, 1, 2, 10)  # name order (0, 1, 10, 2) differs from index order
LENGTH = 5


def walker_episode(rng: np.random.Generator) -> dict[str, np.ndarray]:
    n = LENGTH + 1
    return {"observation": rng.normal(size=(n, 24)), "action": rng.uniform(-1, 1, (n, 6)),
            "reward": rng.uniform(size=n), "physics": rng.normal(size=(n, 18))}


@pytest.fixture(scope="module")
def archive(tmp_path_factory) -> bytes:
    """An archive laid out like ExORL's <domain>/<algo>.zip: buffer/*.npz and video/*.mp4."""
    tmp = tmp_path_factory.mktemp("episodes")
    rng = np.random.default_rng(0)
    paths = [write_episode(tmp, i, walker_episode(rng), timestamp="episode") for i in INDICES]
    bio = io.BytesIO()
    with zipfile.ZipFile(bio, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in paths:
            zf.write(p, f"buffer/{p.name}")
            zf.writestr(f"video/{p.stem}.mp4", b"not a video" * 50)
    return bio.getvalue()


class Server:
    """Serves ``files`` (path -> bytes) with Range / If-Range support; ``cut_after`` sends only
    that many body bytes of the next response, then closes the connection."""

    def __init__(self) -> None:
        self.files: dict[str, bytes] = {}
        self.requests: list[dict[str, str]] = []
        self.sent: list[int] = []  # body bytes written per response
        self.cut_after: int | None = None
        self.ranges = True
        state = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802
                state.requests.append({"path": self.path, **dict(self.headers)})
                data = state.files.get(self.path)
                if data is None:
                    self.send_error(404)
                    return
                etag = '"' + hashlib.md5(data).hexdigest() + '"'
                m = re.match(r"bytes=(\d+)-$", self.headers.get("Range", ""))
                if_range = self.headers.get("If-Range")
                start = int(m[1]) if m and state.ranges and if_range in (None, etag) else 0
                if start >= len(data) > 0:
                    self.send_response(416)
                    self.send_header("Content-Range", f"bytes */{len(data)}")
                    self.end_headers()
                    return
                self.send_response(206 if start else 200)
                if start:
                    self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
                self.send_header("Content-Length", str(len(data) - start))
                self.send_header("ETag", etag)
                self.end_headers()
                body = data[start:]
                if state.cut_after is not None:
                    body, state.cut_after = body[:state.cut_after], None
                    self.close_connection = True  # the connection drops mid-file
                self.wfile.write(body)
                state.sent.append(len(body))

            def log_message(self, *args) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, args=(0.05,),
                                       daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server(archive):
    s = Server()
    s.files["/walker/rnd.zip"] = archive
    yield s
    s.close()


@pytest.fixture(autouse=True)
def _no_waiting(monkeypatch):
    monkeypatch.setattr(dl, "RETRY_WAIT_S", 0.0)


def names(indices) -> list[str]:
    return sorted(f"episode_{i}_{LENGTH}.npz" for i in indices)


def listdir(path: Path) -> list[str]:
    return sorted(p.name for p in path.iterdir()) if path.exists() else []


def test_url_pattern_and_names():
    assert dl.archive_url("walker", "rnd") == "https://dl.fbaipublicfiles.com/exorl/walker/rnd.zip"
    assert dl.archive_url("point_mass_maze", "apt", "http://x/") == \
        "http://x/point_mass_maze/icm_apt.zip"
    with pytest.raises(DownloadError, match="valid algorithms: aps, diayn.*rnd"):
        dl.resolve("walker", "rdn")
    with pytest.raises(DownloadError, match="valid domains: cheetah, jaco, point_mass_maze"):
        dl.resolve("humanoid", "rnd")
    with pytest.raises(DownloadError, match="no cartpole environment"):
        dl.resolve("cartpole", "rnd")


def test_download_unpacks_loads_and_second_run_does_nothing(server, tmp_path, archive):
    report = download("walker", "rnd", root=tmp_path, base=server.url, progress=False)
    directory = tmp_path / "walker" / "rnd"
    assert (report.extracted, report.kept, report.episodes) == (4, 0, 4)
    assert report.downloaded_bytes == len(archive)
    assert listdir(directory / "buffer") == names(INDICES)
    assert listdir(directory) == ["buffer", "download.json"]  # no zip, .part or staging left
    ds = load_dataset("rnd", "walker", "states", root=tmp_path, progress=False)
    assert (ds.n_episodes, ds.n_transitions, ds.observation_shape) == (4, 4 * LENGTH, (24,))

    n = len(server.requests)
    again = download("walker", "rnd", root=tmp_path, base=server.url, progress=False)
    assert again.up_to_date and again.episodes == 4
    assert len(server.requests) == n  # not even a request
    # a lost episode is noticed and restored
    (directory / "buffer" / names([2])[0]).unlink()
    third = download("walker", "rnd", root=tmp_path, base=server.url, progress=False)
    assert (third.extracted, third.kept) == (1, 3)


def test_resume_after_a_cut_uses_a_range_request(server, tmp_path, archive):
    half = len(archive) // 2
    server.cut_after = half
    with pytest.raises(DownloadError, match="cut.*Rerun the same command to resume"):
        download("walker", "rnd", root=tmp_path, base=server.url, progress=False, retries=0)
    directory = tmp_path / "walker" / "rnd"
    assert (directory / "rnd.zip.part").stat().st_size == half
    assert not (directory / "rnd.zip").exists() and not (directory / "buffer").exists()

    report = download("walker", "rnd", root=tmp_path, base=server.url, progress=False,
                      keep_archive=True)
    assert server.requests[-1]["Range"] == f"bytes={half}-"
    assert "If-Range" in server.requests[-1]
    assert report.downloaded_bytes == len(archive) - half
    assert (directory / "rnd.zip").read_bytes() == archive  # byte-identical
    assert listdir(directory) == ["buffer", "download.json", "rnd.zip"]


def test_a_cut_is_retried_within_one_call(server, tmp_path, archive):
    server.cut_after = 100
    download("walker", "rnd", root=tmp_path, base=server.url, progress=False, keep_archive=True)
    assert [r.get("Range") for r in server.requests] == [None, "bytes=100-"]
    assert (tmp_path / "walker" / "rnd" / "rnd.zip").read_bytes() == archive


def test_complete_or_stale_part_files(server, tmp_path, archive):
    directory = tmp_path / "walker" / "rnd"
    directory.mkdir(parents=True)
    url = f"{server.url}/walker/rnd.zip"
    part, meta = directory / "rnd.zip.part", directory / "rnd.zip.part.json"
    # complete but never renamed (killed just before): the server answers 416, nothing is fetched
    part.write_bytes(archive)
    meta.write_text(json.dumps({"url": url, "validator": None}))
    report = download("walker", "rnd", root=tmp_path, base=server.url, progress=False,
                      keep_archive=True)
    assert report.downloaded_bytes == 0 and server.requests[-1]["Range"] == f"bytes={len(archive)}-"
    assert (directory / "rnd.zip").read_bytes() == archive
    # a .part of an older version of the file: If-Range makes the server send the whole new one
    for p in directory.iterdir():
        if p.is_file():
            p.unlink()
    part.write_bytes(b"old" * 100)
    meta.write_text(json.dumps({"url": url, "validator": '"old-etag"'}))
    (directory / "download.json").unlink(missing_ok=True)
    download("walker", "rnd", root=tmp_path, base=server.url, progress=False, keep_archive=True)
    assert server.requests[-1]["If-Range"] == '"old-etag"'
    assert (directory / "rnd.zip").read_bytes() == archive


def test_server_without_ranges_starts_over(server, tmp_path, archive):
    server.cut_after, server.ranges = 100, False
    download("walker", "rnd", root=tmp_path, base=server.url, progress=False, keep_archive=True)
    assert server.requests[-1].get("Range") == "bytes=100-"  # asked, got a 200
    assert (tmp_path / "walker" / "rnd" / "rnd.zip").read_bytes() == archive


def test_first_n_episodes_by_index(server, tmp_path):
    report = download("walker", "rnd", root=tmp_path, base=server.url, episodes=3,
                      progress=False)
    assert (report.episodes, report.archive_episodes) == (3, 4)
    assert listdir(tmp_path / "walker" / "rnd" / "buffer") == names([0, 1, 2])
    n = len(server.requests)
    assert download("walker", "rnd", root=tmp_path, base=server.url, episodes=2,
                    progress=False).up_to_date
    assert len(server.requests) == n
    with pytest.raises(DownloadError, match="positive integer"):
        download("walker", "rnd", root=tmp_path, base=server.url, episodes=0)


def test_404_is_clear_and_leaves_nothing(server, tmp_path):
    with pytest.raises(DownloadError, match=r"walker/proto.zip was not found \(HTTP 404\)"):
        download("walker", "proto", root=tmp_path / "data", base=server.url, progress=False)
    assert not (tmp_path / "data").exists()


def test_no_network_is_clear(tmp_path):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(DownloadError, match="Cannot reach .*network connection"):
        download("walker", "rnd", root=tmp_path / "data", base=f"http://127.0.0.1:{port}",
                 progress=False, timeout=5)
    assert not (tmp_path / "data").exists()


def corrupted(archive: bytes, stored: bool = False) -> bytes:
    """The archive with bytes of one episode's data flipped: deflate fails, or for a stored
    (uncompressed) member, its CRC-32."""
    if stored:
        bio = io.BytesIO()
        with zipfile.ZipFile(io.BytesIO(archive)) as src, zipfile.ZipFile(bio, "w") as dst:
            for info in src.infolist():
                dst.writestr(info.filename, src.read(info), zipfile.ZIP_STORED)
        archive = bio.getvalue()
    data = bytearray(archive)
    with zipfile.ZipFile(io.BytesIO(archive)) as zf:
        info = zf.getinfo(f"buffer/{names([1])[0]}")
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    for i in range(start + 20, start + 60):
        data[i] ^= 0xFF
    return bytes(data)


@pytest.mark.parametrize("damage", ["deflate", "crc", "not_a_zip", "truncated"])
def test_corrupt_archive_is_clear_and_keeps_the_buffer(server, tmp_path, archive, damage):
    server.files["/walker/rnd.zip"] = {"not_a_zip": b"x" * 5000,
                                       "truncated": archive[:len(archive) // 2]}.get(damage) \
        or corrupted(archive, stored=damage == "crc")
    buffer = tmp_path / "walker" / "rnd" / "buffer"
    buffer.mkdir(parents=True)
    (buffer / names([0])[0]).write_bytes(b"an older copy")
    (buffer / "mine_99_5.npz").write_bytes(b"the user's")
    match = {"crc": "Bad CRC-32", "deflate": "decompressing", "not_a_zip": "not a valid zip",
             "truncated": "not a valid zip archive .*the download is incomplete"}
    with pytest.raises(CorruptArchiveError, match=match[damage]) as err:
        download("walker", "rnd", root=tmp_path, base=server.url, progress=False)
    assert "rerun" in str(err.value) and "nothing in" in str(err.value)
    assert (buffer / names([0])[0]).read_bytes() == b"an older copy"
    assert (buffer / "mine_99_5.npz").read_bytes() == b"the user's"
    assert listdir(buffer.parent) == ["buffer"]  # no archive, .part, staging or record
    # the server is fixed: a rerun downloads afresh and replaces the older copy
    server.files["/walker/rnd.zip"] = archive
    download("walker", "rnd", root=tmp_path, base=server.url, progress=False)
    assert listdir(buffer) == sorted(names(INDICES) + ["mine_99_5.npz"])


def test_checksum_when_known(server, tmp_path, archive, monkeypatch):
    monkeypatch.setitem(dl.SHA256, ("walker", "rnd"), "0" * 64)
    with pytest.raises(CorruptArchiveError, match="sha256"):
        download("walker", "rnd", root=tmp_path, base=server.url, progress=False)
    assert not (tmp_path / "walker").exists()
    monkeypatch.setitem(dl.SHA256, ("walker", "rnd"), hashlib.sha256(archive).hexdigest())
    assert download("walker", "rnd", root=tmp_path, base=server.url, progress=False).episodes == 4


def test_disk_problems_are_clear(server, tmp_path, monkeypatch):
    (tmp_path / "afile").write_text("")
    with pytest.raises(DownloadError, match="Cannot write .*--root DIR or --out DIR"):
        download("walker", "rnd", root=tmp_path / "afile", base=server.url, progress=False)

    class Usage:
        free = 10

    monkeypatch.setattr(dl.shutil, "disk_usage", lambda path: Usage)
    with pytest.raises(DownloadError, match="Not enough disk space .* 10 B free"):
        download("walker", "rnd", root=tmp_path / "data", base=server.url, progress=False)
    assert not (tmp_path / "data").exists()


def test_cli(server, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(dl.URL_ENV_VAR, server.url)
    root = str(tmp_path)
    assert main(["download", "--domain", "walker", "--algo", "rnd", "--episodes", "2",
                 "--root", root, "--no-progress"]) == 0
    assert "2 of the archive's 4 episode(s)" in capsys.readouterr().out
    assert main(["download", "--list", "--root", root]) == 0
    out = capsys.readouterr().out
    assert server.url in out and "icm_apt" in out
    walker = next(line for line in out.splitlines() if line.startswith("walker"))
    assert walker.split() == ["walker", "-", "-", "-", "-", "-", "-", "-", "2", "-"]
    assert main(["download", "--domain", "walker", "--algo", "nope", "--root", root]) == 1
    assert "valid algorithms" in capsys.readouterr().err
    assert main(["download", "--domain", "walker", "--algo", "proto", "--root", root,
                 "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "HTTP 404" in err and "Traceback" not in err
    assert main(["download", "--root", root]) == 1
    assert "--domain and --algo" in capsys.readouterr().err


def test_a_range_resume_fetches_only_the_rest(server, tmp_path, archive):
    """The server (127.0.0.1 only) honours Range and drops the connection at 40%: the
    resumed file is byte-identical, and the bytes sent after the drop are the rest only."""
    assert server.url.startswith("http://127.0.0.1:")
    cut = len(archive) * 2 // 5
    server.cut_after = cut
    with pytest.raises(DownloadError, match="cut"):
        download("walker", "rnd", root=tmp_path, base=server.url, progress=False, retries=0)
    assert server.sent == [cut]
    download("walker", "rnd", root=tmp_path, base=server.url, progress=False, keep_archive=True)
    assert [r.get("Range") for r in server.requests] == [None, f"bytes={cut}-"]
    assert server.sent == [cut, len(archive) - cut]  # the rest, not the whole file again
    assert (tmp_path / "walker" / "rnd" / "rnd.zip").read_bytes() == archive


def test_a_cut_stored_archive_is_called_cut_not_foreign(server, tmp_path, archive):
    """An uncompressed archive cut after a whole .npz (itself a zip) opened as that .npz and
    was blamed as "not an ExORL dataset"."""
    stored = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(archive)) as src, zipfile.ZipFile(stored, "w") as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info), zipfile.ZIP_STORED)
    data = stored.getvalue()
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        last = zf.infolist()[-1]  # a video after the last episode
    server.files["/walker/rnd.zip"] = data[:last.header_offset + 40]
    with pytest.raises(CorruptArchiveError, match="is cut short: its zip directory") as err:
        download("walker", "rnd", root=tmp_path, base=server.url, progress=False)
    assert "not an ExORL dataset" not in str(err.value)
    assert listdir(tmp_path / "walker" / "rnd") == []
