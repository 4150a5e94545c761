"""Per-step logs that a resumed run continues.

SB3 opens ``progress.csv`` in "w" mode and a TensorBoard run as a new events file, so a resume
lost the earlier rows, or kept beside them those a killed run wrote after its last checkpoint.
Here a resume from step ``S`` keeps every row up to ``S``, drops the later ones (they are
redone) and appends.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from pathlib import Path

from stable_baselines3.common.logger import (
    CSVOutputFormat,
    KVWriter,
    Logger,
    TensorBoardOutputFormat,
    make_output_format,
)

from srcp_gym.atomic import write_text_atomic

STEP_KEY = "time/total_timesteps"


def trim_csv(path: Path, step: int) -> list[str]:
    """Keep the rows of ``path`` up to ``step`` (and none a kill cut short); its keys."""
    lines = path.read_text().splitlines(keepends=True) if path.exists() else []
    if not lines or not lines[0].endswith("\n"):
        path.unlink(missing_ok=True)
        return []
    keys = lines[0].rstrip("\n").split(",")
    at = keys.index(STEP_KEY) if STEP_KEY in keys else None
    kept = [lines[0]]
    for line in lines[1:]:
        fields = next(csv.reader([line]), [])
        if not line.endswith("\n") or len(fields) != len(keys):
            continue  # half a row: the kill came mid-write
        try:
            row_step = float(fields[at]) if at is not None else 0.0
        except ValueError:
            continue
        if row_step <= step:
            kept.append(line)
    write_text_atomic(path, "".join(kept))
    return keys


class _AppendingCSV(CSVOutputFormat):
    """SB3's CSV writer continuing an existing file with header ``keys``."""

    def __init__(self, filename: Path, keys: list[str]):  # noqa: D107 - SB3's fields
        self.file = open(filename, "r+")  # noqa: SIM115 - closed by close(); r+: SB3 rewrites
        self.file.seek(0, os.SEEK_END)
        self.keys = list(keys)
        self.separator, self.quotechar = ",", '"'


class _PurgingTensorBoard(TensorBoardOutputFormat):
    """SB3's TensorBoard writer whose readers drop the events from ``purge_step`` on that an
    earlier events file of the folder holds (the killed run's, after its checkpoint)."""

    def __init__(self, folder: str, purge_step: int | None):  # noqa: D107
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=folder, purge_step=purge_step)
        self._is_closed = False


def resumable_logger(folder: str | os.PathLike, formats: Sequence[str], step: int,
                     tensorboard_dir: str | os.PathLike | None = None) -> Logger:
    """SB3's ``configure(folder, formats)``, continuing the logs of a run resumed from
    ``step`` (0: a fresh run, which starts them afresh). ``"tensorboard"`` writes to
    ``tensorboard_dir`` (default ``folder``), purging the events after ``step``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    writers: list[KVWriter] = []
    for fmt in formats:
        if fmt == "csv" and step > 0 and (keys := trim_csv(folder / "progress.csv", step)):
            writers.append(_AppendingCSV(folder / "progress.csv", keys))
        elif fmt == "tensorboard":
            writers.append(_PurgingTensorBoard(str(tensorboard_dir or folder),
                                               step + 1 if step > 0 else None))
        else:
            writers.append(make_output_format(fmt, str(folder)))
    return Logger(folder=str(folder), output_formats=writers)
