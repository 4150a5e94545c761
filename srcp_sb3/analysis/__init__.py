"""Representation and protocol analyses of a run (the paper's figures beyond the tables).

One module per analysis: ``probe`` (linear probe of the encoder onto the physics state),
``value`` (value–return Spearman correlations), ``budget`` (return against the inference
budget). Each writes JSON plus PNG under ``<run>/analysis/``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

ANALYSIS_DIR = "analysis"


def analysis_dir(run: str | os.PathLike) -> Path:
    """``<run>/analysis`` (created)."""
    out = Path(run) / ANALYSIS_DIR
    out.mkdir(parents=True, exist_ok=True)
    return out


def save_figure(fig: Any, path: str | os.PathLike, dpi: int = 110) -> Path:
    """``fig.savefig`` atomically (a reader never sees half a PNG), then close it."""
    import matplotlib.pyplot as plt

    from srcp_gym.atomic import atomic_path

    with atomic_path(path, keep_suffix=True) as tmp:
        fig.savefig(tmp, dpi=dpi)
    plt.close(fig)
    return Path(path)


def pyplot():
    """matplotlib's pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
