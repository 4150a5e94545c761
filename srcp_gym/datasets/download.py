"""``srcp download``: fetch and unpack ExORL's published datasets.

ExORL (``denisyarats/exorl``, ``download.sh``) publishes one zip per domain and exploration
algorithm at ``https://dl.fbaipublicfiles.com/exorl/<domain>/<algo>.zip``; its script unzips it
into ``datasets/<domain>/<algo>/``, so the archive holds the episodes under ``buffer/`` (and
episode videos under ``video/``, which we skip). Here the episodes go to
``<root>/<domain>/<algo>/buffer/`` (root ``$SRCP_DATA`` or ``~/.srcp/datasets``), where
:func:`srcp_gym.datasets.load_dataset` finds them.

Safety:

- The archive is downloaded to ``<dataset dir>/<algo>.zip.part`` and renamed to ``<algo>.zip``
  only once its size matches the server's (Content-Length / Content-Range) and, where one is
  known, its sha256. A cut download resumes with ``Range: bytes=N-`` (``If-Range`` guards
  against a file that changed on the server; a server that ignores ranges answers 200 and we
  start over).
- Episodes are extracted into a staging folder one by one (temporary file, then rename),
  each checked against the zip's CRC, and moved into ``buffer/`` only when every wanted
  episode has been extracted: a corrupt archive leaves the buffer as it was.
- ``download.json`` beside the buffer records what was unpacked, so a second run with the
  same request makes no network request.

ExORL publishes no checksums, so :data:`SHA256` is empty: only the size and the zip's own
CRC-32s are checked. Add ``(domain, algo): hexdigest`` entries there if checksums appear.
"""

from __future__ import annotations

import contextlib
import http.client
import json
import os
import re
import shutil
import time
import urllib.error
import urllib.request
import zipfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from ..atomic import atomic_path, write_json_atomic
from .errors import DatasetError
from .exorl import parse_episode_file_name, scan_buffer
from .paths import BUFFER_DIR, ENV_VAR, collection_directory, dataset_name, default_root

EXORL_URL = "https://dl.fbaipublicfiles.com/exorl"
URL_ENV_VAR = "SRCP_EXORL_URL"
# ExORL's README: 6 DMC domains × 9 URLB algorithms. srcp has no cartpole domain.
EXORL_DOMAINS = ("cartpole", "cheetah", "jaco", "point_mass_maze", "quadruped", "walker")
EXORL_ALGOS = ("aps", "diayn", "disagreement", "icm", "icm_apt", "proto", "random", "rnd", "smm")
ALGO_ALIASES = {"apt": "icm_apt"}  # the paper's "APT" is ExORL's APT(ICM) dataset
# Known sha256 of the archives, (domain, algo) -> hex digest. ExORL publishes none.
SHA256: dict[tuple[str, str], str] = {}
MARKER = "download.json"
STAGING_DIR = ".unpack"
CHUNK = 1 << 20
RETRY_WAIT_S = 2.0  # first back-off between retries of a cut download; doubles each time
_CONTENT_RANGE = re.compile(r"bytes\s+(\d+)-(\d+)/(\d+|\*)")
_CUT_ERRORS = (OSError, http.client.HTTPException)  # what a dropped connection raises mid-body


class DownloadError(DatasetError):
    """A download that failed: unknown dataset, network, HTTP error, or a disk problem."""


class CorruptArchiveError(DownloadError):
    """A downloaded archive that is not a valid zip of ExORL episodes."""


@dataclass
class DownloadReport:
    """What ``download`` did: bytes fetched, episodes extracted or already present."""

    directory: Path
    buffer: Path
    url: str
    episodes: int = 0  # episodes of this request now in the buffer
    extracted: int = 0
    kept: int = 0  # already present with the right size
    downloaded_bytes: int = 0
    archive_episodes: int = 0
    up_to_date: bool = False  # nothing to do: no request was made
    archive: Path | None = None  # kept archive (--keep-archive)


@dataclass(frozen=True)
class ListingRow:
    domain: str
    algo: str
    local_episodes: int
    downloaded: bool  # has a download.json (unpacked by `srcp download`)


# -- names and places ---------------------------------------------------------------------------
def supported_domains() -> list[str]:
    """ExORL's domains that srcp has an environment for."""
    from ..domains import DOMAINS

    return [d for d in EXORL_DOMAINS if d in DOMAINS]


def resolve(domain: str, algo: str) -> tuple[str, str]:
    """Check ``domain``/``algo`` against what ExORL publishes; ``(domain, ExORL algo)``."""
    algo = ALGO_ALIASES.get(algo, algo)
    domains = supported_domains()
    if domain not in domains:
        extra = (" ExORL also publishes cartpole, but srcp has no cartpole environment."
                 if domain != "cartpole" else " srcp has no cartpole environment to use it with.")
        raise DownloadError(f"ExORL publishes no dataset for domain {domain!r} that srcp can "
                            f"use; valid domains: {', '.join(domains)}.{extra}")
    if algo not in EXORL_ALGOS:
        aliases = ", ".join(f"{k} = {v}" for k, v in ALGO_ALIASES.items())
        raise DownloadError(f"ExORL publishes no {algo!r} dataset; valid algorithms: "
                            f"{', '.join(EXORL_ALGOS)} ({aliases}).")
    return domain, algo


def base_url(override: str | None = None) -> str:
    """``override``, else ``$SRCP_EXORL_URL``, else ExORL's bucket."""
    return (override or os.environ.get(URL_ENV_VAR) or EXORL_URL).rstrip("/")


def archive_url(domain: str, algo: str, base: str | None = None) -> str:
    """``<base>/<domain>/<algo>.zip``, ExORL's ``download.sh`` pattern."""
    domain, algo = resolve(domain, algo)
    return f"{base_url(base)}/{domain}/{algo}.zip"


def _disk_error(exc: OSError, what: str) -> DownloadError:
    import errno

    where = exc.filename or what
    full = exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC))
    fix = "Free some disk space, or choose" if full else "Choose"
    return DownloadError(f"Cannot write {where} ({exc.strerror or exc}). {fix} a folder you can "
                         f"write to with --root DIR or --out DIR (or ${ENV_VAR}); rerun to "
                         "continue (what is complete is kept).")


@contextlib.contextmanager
def _disk(what: str) -> Iterator[None]:
    """Turn file-system errors (not network ones, also OSErrors) into a DownloadError."""
    try:
        yield
    except DownloadError:
        raise
    except urllib.error.URLError:
        raise
    except OSError as exc:
        raise _disk_error(exc, what) from exc


@contextlib.contextmanager
def _lock(directory: Path) -> Iterator[None]:
    """One `srcp download` per dataset directory: two would write the same .part file."""
    try:
        import fcntl
    except ImportError:  # Windows: no advisory locks; the user must not run two at once
        yield
        return
    fd = os.open(directory, os.O_RDONLY)  # lock the folder itself: no lock file to leave behind
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise DownloadError(f"Another `srcp download` is writing to {directory}; wait for "
                                "it to finish.") from None
        yield
    finally:
        os.close(fd)


@contextlib.contextmanager
def _made_dirs(directory: Path) -> Iterator[None]:
    """Create ``directory`` (and parents); on failure remove those we created that are still
    empty, so a failed first download leaves no trace."""
    missing = []
    p = directory
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    with _disk(str(directory)):
        directory.mkdir(parents=True, exist_ok=True)
    try:
        yield
    except BaseException:
        for d in missing:  # deepest first
            try:
                d.rmdir()
            except OSError:  # not empty (a .part to resume from) or gone
                break
        raise


def _check_space(directory: Path, needed: int, what: str) -> None:
    free = shutil.disk_usage(directory).free
    if needed > free:
        raise DownloadError(f"Not enough disk space in {directory} for {what}: need "
                            f"{_size(needed)}, {_size(free)} free. Free some space or choose "
                            "another --root / --out.")


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if abs(n) < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n} B"


# -- HTTP -----------------------------------------------------------------------------------------
def _open(url: str, offset: int, validator: str | None, timeout: float):
    headers = {"User-Agent": "srcp-download", "Accept-Encoding": "identity"}
    if offset:
        headers["Range"] = f"bytes={offset}-"
        if validator:
            headers["If-Range"] = validator  # a changed file comes back whole (200)
    return urllib.request.urlopen(urllib.request.Request(url, headers=headers), timeout=timeout)


def _http_error(exc: urllib.error.HTTPError, url: str) -> DownloadError:
    if exc.code == 404:
        return DownloadError(f"{url} was not found (HTTP 404). ExORL may have moved or removed "
                             "this dataset; check the URL in a browser, or point --base-url / "
                             f"${URL_ENV_VAR} at a mirror holding <domain>/<algo>.zip.")
    return DownloadError(f"The server refused {url}: HTTP {exc.code} {exc.reason}. Try again "
                         f"later, or point --base-url / ${URL_ENV_VAR} at a mirror.")


def _total_of_416(exc: urllib.error.HTTPError) -> int | None:
    m = re.search(r"/(\d+)", exc.headers.get("Content-Range", "") if exc.headers else "")
    return int(m[1]) if m else None


def fetch(url: str, dest: str | os.PathLike, *, sha256: str | None = None, progress: bool = True,
          retries: int = 3, timeout: float = 60.0) -> int:
    """Download ``url`` to ``dest`` through ``dest.part``, resuming a partial ``.part`` with a
    range request; ``dest`` appears only complete (size, and ``sha256`` when given, checked).
    A connection cut mid-file is retried ``retries`` times. Returns the bytes fetched now."""
    dest = Path(dest)
    part = dest.with_name(dest.name + ".part")
    meta = dest.with_name(dest.name + ".part.json")  # the URL and validator of the .part
    fetched = 0
    attempt = 0
    while True:
        with _disk(str(part)):
            offset, validator = _resume_state(part, meta, url)
        try:
            done, n = _fetch_once(url, part, meta, offset, validator, progress, timeout)
        except _Cut as cut:
            fetched += cut.fetched
            if attempt >= retries:
                raise DownloadError(f"The download of {url} was cut ({cut.reason}) after "
                                    f"{_size(cut.received)} of {_size(cut.total or 0)}. Rerun "
                                    "the same command to resume from there.") from None
            time.sleep(RETRY_WAIT_S * 2 ** attempt)
            attempt += 1
            continue
        fetched += n
        if done:
            break
    with _disk(str(dest)):
        if sha256 is not None:
            digest = _sha256(part)
            if digest != sha256.lower():
                part.unlink()
                meta.unlink(missing_ok=True)
                raise CorruptArchiveError(f"{url} has sha256 {digest}, expected {sha256}; the "
                                          "download was damaged or the file changed. Deleted "
                                          "it; rerun to download it again.")
        os.replace(part, dest)
        meta.unlink(missing_ok=True)
    return fetched


class _Cut(Exception):
    def __init__(self, reason: str, received: int, total: int | None, fetched: int):
        super().__init__(reason)
        self.reason, self.received, self.total, self.fetched = reason, received, total, fetched


def _resume_state(part: Path, meta: Path, url: str) -> tuple[int, str | None]:
    if not part.exists():
        return 0, None
    try:
        info = json.loads(meta.read_text())
    except (OSError, ValueError):
        info = {}
    if info.get("url") != url:  # a .part of another file (or of unknown origin): start over
        part.unlink()
        return 0, None
    return part.stat().st_size, info.get("validator")


def _fetch_once(url: str, part: Path, meta: Path, offset: int, validator: str | None,
                progress: bool, timeout: float) -> tuple[bool, int]:
    """One request; ``(complete, bytes fetched)``. Raises _Cut for a connection that drops."""
    try:
        resp = _open(url, offset, validator, timeout)
    except urllib.error.HTTPError as exc:
        if exc.code == 416 and offset:  # our .part is as long as the file, or longer
            if _total_of_416(exc) == offset:
                return True, 0
            part.unlink()
            return False, 0
        if exc.code >= 500 or exc.code == 429:
            raise _Cut(f"HTTP {exc.code} {exc.reason}", offset, None, 0) from None
        raise _http_error(exc, url) from None
    except urllib.error.URLError as exc:
        raise DownloadError(f"Cannot reach {url} ({exc.reason}). Check your network connection "
                            "(and proxy settings: $https_proxy), or point --base-url / "
                            f"${URL_ENV_VAR} at a reachable mirror.") from None
    except (TimeoutError, http.client.HTTPException, ConnectionError) as exc:
        raise _Cut(f"{type(exc).__name__}: {exc}", offset, None, 0) from None
    with resp:
        status = resp.status
        length = resp.headers.get("Content-Length")
        length = int(length) if length and length.isdigit() else None
        if status == 206:
            m = _CONTENT_RANGE.match(resp.headers.get("Content-Range", ""))
            if not m or int(m[1]) != offset:  # not the range we asked for: start over
                part.unlink(missing_ok=True)
                return False, 0
            total = int(m[3]) if m[3] != "*" else None
            mode = "ab"
        elif status == 200:  # the whole file: no range support, or it changed (If-Range)
            offset, total, mode = 0, length, "wb"
        else:
            raise DownloadError(f"Unexpected HTTP {status} for {url}.")
        with _disk(str(part)):
            part.parent.mkdir(parents=True, exist_ok=True)
            if total is not None:
                _check_space(part.parent, total - offset, f"the archive ({_size(total)})")
            validator = resp.headers.get("ETag") or resp.headers.get("Last-Modified")
            write_json_atomic(meta, {"url": url, "validator": validator, "total": total})
        received = offset
        bar = _bar(progress, total=total, initial=offset, unit="B", desc=PurePosixPath(url).name)
        try:
            with _disk(str(part)), open(part, mode) as f:
                while True:
                    try:
                        chunk = resp.read(CHUNK)
                    except _CUT_ERRORS as exc:
                        raise _Cut(f"{type(exc).__name__}: {exc}", received, total,
                                   received - offset) from None
                    if not chunk:
                        break
                    f.write(chunk)
                    received += len(chunk)
                    bar.update(len(chunk))
        finally:
            bar.close()
    if total is not None and received != total:
        if received > total:  # more than announced: the .part cannot be trusted
            part.unlink(missing_ok=True)
        raise _Cut("the connection closed early" if received < total else
                   "the server sent more than it announced", received, total, received - offset)
    return True, received - offset


def _sha256(path: Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(CHUNK), b""):
            h.update(chunk)
    return h.hexdigest()


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _bar(progress: bool, **kwargs):
    if not progress:
        return _NoBar()
    from tqdm.auto import tqdm

    if kwargs.get("unit") == "B":
        kwargs.update(unit_scale=True, unit_divisor=1024)
    return tqdm(**kwargs)


# -- unpacking ------------------------------------------------------------------------------------
def archive_episodes(zf: zipfile.ZipFile) -> list[zipfile.ZipInfo]:
    """The episode members (``.../buffer/<stamp>_<index>_<length>.npz``), by episode index."""
    found = []
    for info in zf.infolist():
        p = PurePosixPath(info.filename)
        if info.is_dir() or len(p.parts) < 2 or p.parts[-2] != BUFFER_DIR:
            continue
        parsed = parse_episode_file_name(p.name)
        if parsed is not None and not p.name.startswith("."):
            found.append((parsed[0], p.name, info))
    return [info for _, _, info in sorted(found, key=lambda t: t[:2])]


def _has_size(path: Path, size: int) -> bool:
    try:
        return path.stat().st_size == size
    except OSError:
        return False


def unpack(archive: str | os.PathLike, buffer: str | os.PathLike, episodes: int | None = None,
           *, progress: bool = True) -> tuple[list[tuple[str, int]], int, int]:
    """Extract the first ``episodes`` episodes (all when None) of an ExORL archive into
    ``buffer``. Episodes already there with the right size are kept. Each is extracted to a
    staging folder beside the buffer and CRC-checked; the buffer changes only once all are.
    Returns (every episode of the archive as (name, size), extracted, kept)."""
    archive, buffer = Path(archive), Path(buffer)
    staging = buffer.parent / STAGING_DIR
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, EOFError, ValueError) as exc:
        raise CorruptArchiveError(
            f"{archive} is not a valid zip archive ({exc}): the download is incomplete or "
            "damaged (a cut connection, or a server that sent fewer bytes than the file "
            "has).") from None
    with zf:
        if zf.infolist() and min(i.header_offset for i in zf.infolist()) > 0:
            # The table of contents found is not the file's own (ExORL's begins at byte 0): a
            # cut file ending in a stored .npz, whose own zip directory zipfile took instead.
            raise CorruptArchiveError(
                f"{archive} is cut short: its zip directory (at the end of the file) is "
                "missing, so the download is incomplete (a cut connection, or a server that "
                "sent fewer bytes than the file has).")
        members = archive_episodes(zf)
        if not members:
            raise CorruptArchiveError(f"{archive} holds no episodes under {BUFFER_DIR}/ "
                                      "(*_<index>_<length>.npz); it is not an ExORL dataset.")
        wanted = members if episodes is None else members[:episodes]
        todo = [m for m in wanted
                if not _has_size(buffer / PurePosixPath(m.filename).name, m.file_size)]
        with _disk(str(staging)):
            staging.mkdir(parents=True, exist_ok=True)
            _check_space(staging, sum(m.file_size for m in todo), f"{len(todo)} episode(s)")
        bar = _bar(progress, total=len(todo), unit="ep", desc="unpacking")
        try:
            for info in todo:
                target = staging / PurePosixPath(info.filename).name
                if not _has_size(target, info.file_size):  # else: left by an interrupted run
                    _extract(zf, info, target, archive)
                bar.update()
        finally:
            bar.close()
    with _disk(str(buffer)):
        buffer.mkdir(parents=True, exist_ok=True)
        for info in todo:
            name = PurePosixPath(info.filename).name
            os.replace(staging / name, buffer / name)
        shutil.rmtree(staging, ignore_errors=True)
    listing = [(PurePosixPath(m.filename).name, m.file_size) for m in members]
    return listing, len(todo), len(wanted) - len(todo)


def _extract(zf: zipfile.ZipFile, info: zipfile.ZipInfo, target: Path, archive: Path) -> None:
    with atomic_path(target) as tmp:
        try:
            with zf.open(info) as src, _disk(str(tmp)), open(tmp, "wb") as dst:
                shutil.copyfileobj(src, dst, CHUNK)  # ZipExtFile checks the CRC at the end
        except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as exc:
            raise CorruptArchiveError(f"{archive} is corrupt: {info.filename}: {exc}.") from None
        if tmp.stat().st_size != info.file_size:
            raise CorruptArchiveError(f"{archive} is corrupt: {info.filename} has "
                                      f"{tmp.stat().st_size} bytes, the zip says "
                                      f"{info.file_size}.")


# -- the command ------------------------------------------------------------------------------
def _up_to_date(directory: Path, buffer: Path, url: str, episodes: int | None
                ) -> DownloadReport | None:
    """The report of an earlier download that already satisfies this request, else None."""
    try:
        record = json.loads((directory / MARKER).read_text())
        listing = [(str(n), int(s)) for n, s in record["archive_episodes"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if record.get("url") != url:
        return None
    wanted = listing if episodes is None else listing[:episodes]
    if all(_has_size(buffer / name, size) for name, size in wanted):
        return DownloadReport(directory, buffer, url, episodes=len(wanted), kept=len(wanted),
                              archive_episodes=len(listing), up_to_date=True)
    return None


def download(domain: str, algo: str, *, episodes: int | None = None,
             root: str | os.PathLike | None = None, out: str | os.PathLike | None = None,
             base: str | None = None, keep_archive: bool = False, progress: bool = True,
             retries: int = 3, timeout: float = 60.0) -> DownloadReport:
    """Download ExORL's ``<domain>/<algo>.zip`` and unpack its first ``episodes`` episodes
    (all when None) into ``<root>/<domain>/<algo>/buffer`` (or ``<out>/buffer``).

    Resumable at every stage: a partial archive is resumed, episodes already unpacked are
    kept. The archive is deleted after unpacking unless ``keep_archive``; with it, a later
    request for more episodes needs no new download.
    """
    if episodes is not None and (int(episodes) != episodes or episodes < 1):
        raise DownloadError(f"--episodes must be a positive integer, got {episodes!r}.")
    dataset_name(algo)  # the rule of every dataset name, before ExORL's list
    domain, algo = resolve(domain, algo)
    url = archive_url(domain, algo, base)
    directory = collection_directory(domain, algo, out, root)
    buffer = directory / BUFFER_DIR
    done = _up_to_date(directory, buffer, url, episodes)
    if done is not None:
        return done
    archive = directory / f"{algo}.zip"
    with _made_dirs(directory), _lock(directory):
        fetched_now = False
        fetched = 0
        if not archive.exists():  # a complete archive from --keep-archive is reused
            fetched = fetch(url, archive, sha256=SHA256.get((domain, algo)), progress=progress,
                            retries=retries, timeout=timeout)
            fetched_now = True
        try:
            listing, extracted, kept = unpack(archive, buffer, episodes, progress=progress)
        except CorruptArchiveError as exc:
            shutil.rmtree(directory / STAGING_DIR, ignore_errors=True)
            if fetched_now:  # our own bad bytes: a rerun must download afresh
                archive.unlink(missing_ok=True)
                hint = "Deleted the download; rerun to download it again"
            else:
                hint = f"Delete {archive} and rerun to download it again"
            raise CorruptArchiveError(f"{exc} {hint} (nothing in {buffer} was changed).") \
                from None
        with _disk(str(directory / MARKER)):
            write_json_atomic(directory / MARKER, {
                "source": "exorl", "domain": domain, "algo": algo, "url": url,
                "archive_bytes": archive.stat().st_size, "archive_episodes": listing})
            if not keep_archive:
                archive.unlink()
    n = len(listing) if episodes is None else min(episodes, len(listing))
    return DownloadReport(directory, buffer, url, episodes=n, extracted=extracted, kept=kept,
                          downloaded_bytes=fetched, archive_episodes=len(listing),
                          archive=archive if keep_archive else None)


def listing(root: str | os.PathLike | None = None) -> list[ListingRow]:
    """Every dataset ExORL publishes for srcp's domains, with the local episode count."""
    base = Path(root).expanduser() if root is not None else default_root()
    rows = []
    for domain in supported_domains():
        for algo in EXORL_ALGOS:
            directory = base / domain / algo
            rows.append(ListingRow(domain, algo, len(scan_buffer(directory / BUFFER_DIR)),
                                   (directory / MARKER).is_file()))
    return rows


def format_listing(root: str | os.PathLike | None = None, base: str | None = None) -> str:
    """A domains × algorithms table of the local episode counts ('-': not on disk)."""
    rows = listing(root)
    where = Path(root).expanduser() if root is not None else default_root()
    width = max(len(d) for d in supported_domains())
    cells: dict[str, dict[str, str]] = {}
    for r in rows:
        text = "-" if not r.local_episodes else f"{r.local_episodes}{'' if r.downloaded else '*'}"
        cells.setdefault(r.domain, {})[r.algo] = text
    head = " ".join(f"{a:>{max(len(a), 5)}}" for a in EXORL_ALGOS)
    lines = [f"ExORL datasets ({base_url(base)}/<domain>/<algo>.zip); episodes on disk under "
             f"{where}/<domain>/<algo>/buffer:", f"{'':<{width}} {head}"]
    for domain, by_algo in cells.items():
        lines.append(f"{domain:<{width}} " + " ".join(
            f"{by_algo[a]:>{max(len(a), 5)}}" for a in EXORL_ALGOS))
    lines.append("-: not downloaded; *: episodes not from `srcp download` (collected or copied). "
                 "apt = icm_apt. Get one with `srcp download --domain walker --algo rnd`.")
    return "\n".join(lines)


def describe(report: DownloadReport) -> str:
    """One line for the CLI."""
    if report.up_to_date:
        return (f"{report.buffer}: already holds the {report.episodes} episode(s) asked for; "
                "nothing to do.")
    got = f"downloaded {_size(report.downloaded_bytes)} from {report.url}; " \
        if report.downloaded_bytes else ""
    kept = f" (archive kept at {report.archive})" if report.archive else ""
    return (f"{report.buffer}: {report.episodes} of the archive's {report.archive_episodes} "
            f"episode(s); {got}extracted {report.extracted}, kept {report.kept}{kept}.")


__all__ = ["ALGO_ALIASES", "EXORL_ALGOS", "EXORL_DOMAINS", "EXORL_URL", "SHA256", "URL_ENV_VAR",
           "CorruptArchiveError", "DownloadError", "DownloadReport", "ListingRow", "archive_url",
           "describe", "download", "fetch", "format_listing", "listing", "resolve", "unpack"]
