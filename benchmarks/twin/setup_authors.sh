#!/usr/bin/env bash
# Set up the SRCP authors' code (bofusun/SRCP, folder srcp_zsrl/) in its own venv for the twin harness.
#
#   bash benchmarks/twin/setup_authors.sh PATH_TO_SRCP_CLONE_OR_GIT_DIR [DEST]
#
# DEST defaults to ~/.cache/srcp_twin. Afterwards:
#   export SRCP_AUTHORS_SRC=DEST/src SRCP_AUTHORS_PYTHON=DEST/venv/bin/python
set -euo pipefail

if [ $# -lt 1 ]; then
    echo "usage: $0 PATH_TO_SRCP_CLONE_OR_GIT_DIR [DEST]" >&2
    exit 2
fi
REPO="$1"
DEST="${2:-$HOME/.cache/srcp_twin}"
PYTHON="${PYTHON:-python3}"

# A work-tree clone has REPO/.git; a bare git directory is REPO itself.
if [ -d "$REPO/.git" ]; then
    GIT_DIR="$REPO/.git"
else
    GIT_DIR="$REPO"
fi
git --git-dir="$GIT_DIR" rev-parse --verify HEAD >/dev/null

mkdir -p "$DEST/src"
git --git-dir="$GIT_DIR" archive HEAD srcp_zsrl | tar -x --strip-components=1 -C "$DEST/src"
git --git-dir="$GIT_DIR" rev-parse HEAD > "$DEST/src/COMMIT"

# Python 3.11 rejects a mutable dataclass default (np.ndarray is unhashable).
DMC="$DEST/src/url_benchmark/dmc.py"
sed -i 's/dataclasses.field(default=np.ndarray(\[\]), init=False)/dataclasses.field(default_factory=lambda: np.ndarray([]), init=False)/' "$DMC"
grep -q "default_factory=lambda: np.ndarray(\[\])" "$DMC" || { echo "could not patch $DMC" >&2; exit 1; }

if [ ! -x "$DEST/venv/bin/python" ]; then
    "$PYTHON" -m venv "$DEST/venv"
fi
PIP="$DEST/venv/bin/pip"
"$PIP" install --upgrade pip
# torch first and pinned: a plain `torch` requirement pulls a multi-GB CUDA build.
"$PIP" install torch==2.13.0
"$PIP" install numpy captum hydra-core omegaconf dm_env dm_control termcolor tqdm psutil
"$DEST/venv/bin/python" -c "import torch, captum, hydra, dm_env; print('authors venv ok: torch', torch.__version__)"

echo
echo "export SRCP_AUTHORS_SRC=$DEST/src"
echo "export SRCP_AUTHORS_PYTHON=$DEST/venv/bin/python"
