"""Where datasets live: ``$SRCP_DATA`` or ``~/.srcp/datasets``, laid out as ExORL's
``<root>/<domain>/<algo>/buffer/*.npz``."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

ENV_VAR = "SRCP_DATA"
#: Names taken from files (method, dataset, task, domain) become parts of paths; one rule
#: for every command, so a dataset that ``collect`` accepts is one that ``pretrain`` takes.
SAFE_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
DEFAULT_ROOT = Path("~/.srcp/datasets")
BUFFER_DIR = "buffer"


def safe_name(name: str, what: str) -> str:
    """``name`` if it can be one path component, else a ValueError naming ``what``."""
    if not isinstance(name, str) or not SAFE_NAME_RE.match(name) or ".." in name:
        raise ValueError(f"The {what} name {name!r} cannot be part of a file name: use "
                         "letters, digits and _ . + - only.")
    return name


#: The dataset-name rule, stated in every refusal.
DATASET_NAME_RULE = ("a dataset name is one folder under <root>/<domain>: letters, digits and "
                     "_ . + -, starting with a letter or digit, with no '/' and no '..'")


def dataset_name(name: str) -> str:
    """``name`` if it follows the dataset-name rule (one folder under the data root), else a
    DatasetError stating the rule. The one check of every command taking a dataset name."""
    from .errors import DatasetError

    if not isinstance(name, str) or not SAFE_NAME_RE.match(name) or ".." in name:
        raise DatasetError(f"The dataset name {name!r} cannot be part of a file name: "
                           f"{DATASET_NAME_RULE}.")
    return name


def default_root() -> Path:
    """The dataset root: ``$SRCP_DATA`` when set, else ``~/.srcp/datasets``."""
    value = os.environ.get(ENV_VAR)
    return Path(value).expanduser() if value else DEFAULT_ROOT.expanduser()


def collection_directory(domain: str, name: str, out: str | os.PathLike | None = None,
                         root: str | os.PathLike | None = None) -> Path:
    """Where a collection (collect, download, import-minari) writes: ``out``, else
    ``<root or default_root()>/<domain>/<name>``; ``name`` and the folder's name must pass
    :func:`dataset_name`, as ``pretrain`` will require."""
    dataset_name(name)
    directory = Path(out).expanduser() if out is not None else \
        (Path(root).expanduser() if root is not None else default_root()) / domain / name
    dataset_name(directory.name)
    return directory


@dataclass(frozen=True)
class DatasetLocation:
    """A dataset directory: episodes under ``buffer``, rendered frames under ``pixels``."""

    directory: Path  # <root>/<domain>/<algo>
    buffer: Path  # where the *.npz files are
    name: str  # the algo / dataset name, for messages and ids
    looked_in: tuple[Path, ...] = ()  # every place tried, for the not-found message
    work_dir: Path | None = None  # where derived files go instead (a read-only dataset)

    @property
    def derived(self) -> Path:
        """The folder of what srcp derives from the episodes: frames, reward cache, record."""
        return self.work_dir if self.work_dir is not None else self.directory

    @property
    def pixels(self) -> Path:
        return self.derived / "pixels"

    @property
    def cache(self) -> Path:
        return self.derived / "cache"


def _looks_like_path(name: str) -> bool:
    return os.sep in name or "/" in name or name.startswith((".", "~"))


def locate(name_or_path: str | os.PathLike, domain: str, root: str | os.PathLike | None = None,
           work_dir: str | os.PathLike | None = None) -> DatasetLocation:
    """Resolve a dataset name (``rnd`` -> ``<root>/<domain>/rnd``) or a path.

    A path (a ``PathLike``, or a string with a ``/`` or starting with ``.`` or ``~``) may point
    at the dataset directory (holding ``buffer/``), at the buffer directory itself, or at a
    directory of ``*.npz`` files; a plain name is always looked up under the root and must
    follow :func:`dataset_name`. Nothing is
    checked for existence here. ``work_dir`` moves the derived files (frames, reward cache)
    out of the dataset directory, e.g. for a read-only download.
    """
    import dataclasses

    loc = _locate(name_or_path, domain, root)
    if work_dir is not None:
        loc = dataclasses.replace(loc, work_dir=Path(work_dir).expanduser())
    return loc


def _locate(name_or_path, domain, root) -> DatasetLocation:
    raw = os.fspath(name_or_path)
    candidate = Path(raw).expanduser()
    if isinstance(name_or_path, os.PathLike) or _looks_like_path(raw):
        if candidate.name == BUFFER_DIR:
            return DatasetLocation(candidate.parent, candidate, candidate.parent.name,
                                   (candidate,))
        sub = candidate / BUFFER_DIR
        if sub.is_dir() or not any(candidate.glob("*.npz")):
            return DatasetLocation(candidate, sub, candidate.name, (sub,))
        return DatasetLocation(candidate, candidate, candidate.name, (candidate,))
    dataset_name(raw)
    base = Path(root).expanduser() if root is not None else default_root()
    directory = base / domain / raw
    return DatasetLocation(directory, directory / BUFFER_DIR, raw, (directory / BUFFER_DIR,))
