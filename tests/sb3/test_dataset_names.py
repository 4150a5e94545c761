"""The dataset-name rule: one function (``srcp_gym.datasets.paths.dataset_name``) that every
command taking a dataset name applies, so no name leaves the data root."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from srcp_gym.datasets.paths import DATASET_NAME_RULE, _looks_like_path, dataset_name
from srcp_sb3.cli import main

minari = pytest.importorskip("minari")
MINARI_ID = "srcp/walker-names-v0"


@pytest.fixture(scope="module")
def minari_home(tmp_path_factory):
    """A one-episode Minari dataset made by ``srcp export-minari``."""
    from srcp_gym.datasets import collect
    from srcp_gym.datasets.minari_io import export_minari

    home = tmp_path_factory.mktemp("minari")
    data = tmp_path_factory.mktemp("src") / "random"
    collect("walker", "random", 1, out=data, max_episode_steps=2, workers=0, progress=False)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(home))
        export_minari(data, "walker", "walk", MINARI_ID)
    return home


@pytest.fixture
def place(tmp_path, monkeypatch, minari_home):
    """Work in an empty folder with the data root inside it."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_home))
    monkeypatch.setenv("SRCP_DATA", str(tmp_path / "root"))
    work = tmp_path / "a" / "b" / "c"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    return tmp_path


def commands(name: str) -> dict[str, list[str]]:
    """Every command that takes a dataset name, given ``name``."""
    return {
        "collect": ["collect", "--domain", "cheetah", "--agent", "random", "--episodes", "1",
                    "--max-episode-steps", "2", f"--name={name}", "--workers", "0",
                    "--no-progress"],
        "import-minari": ["import-minari", MINARI_ID, f"--as={name}"],
        "render": ["render", "--domain", "walker", f"--dataset={name}", "--image-size", "16",
                   "--render-quality", "fast", "--workers", "0", "--no-progress"],
        "pretrain": ["pretrain", "--domain", "walker", f"--dataset={name}", "--obs-type",
                     "states", "--steps", "1", "--batch-size", "2", "--out", "run",
                     "--verbose", "0", "--no-progress"],
        "download": ["download", "--domain", "walker", f"--algo={name}", "--base-url",
                     "http://127.0.0.1:9", "--no-progress"],
    }


def files(top: Path) -> set[Path]:
    return {p for p in top.rglob("*")}


@pytest.mark.parametrize("command", ["collect", "import-minari"])
@pytest.mark.parametrize("name", ["../../../x", "", "..", ".hidden", "a/b"])
def test_a_name_cannot_leave_the_data_root(place, capsys, command, name):
    """collect --name and import-minari --as: '../../../x' wrote outside $SRCP_DATA and '' into
    the domain folder (<root>/walker/buffer), both with exit 0."""
    assert main(commands(name)[command]) == 1
    text = capsys.readouterr().err
    assert DATASET_NAME_RULE in text and "Traceback" not in text and text.count("\n") == 1
    assert files(place) == {place / "a", place / "a" / "b", place / "a" / "b" / "c"}


@pytest.mark.parametrize("command, name", [("render", ""), ("pretrain", ""),
                                           ("download", "../x"), ("download", "")])
def test_every_command_states_the_rule(place, capsys, command, name):
    assert main(commands(name)[command]) == 1
    assert DATASET_NAME_RULE in capsys.readouterr().err
    assert not (place / "root").exists()


def test_a_path_to_a_dataset_folder_still_works(place, capsys):
    """--dataset takes a path too (documented): a '/' or a leading '.' makes it one."""
    from srcp_gym.datasets import collect

    collect("walker", "random", 1, out=place / "mine", max_episode_steps=3, workers=0,
            progress=False)
    assert main(commands("../../../mine")["render"]) == 0
    assert (place / "mine" / "pixels").is_dir()


NAMES = st.one_of(st.sampled_from(["", ".", "..", "../x", "a/b", ".a", "a..b", "/ab", "a b",
                                   "é", "~a", "a", "b-1", "a.b"]),
                  st.text(alphabet="ab1._-/ ~", max_size=5))


@settings(max_examples=10, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=NAMES)
def test_property_every_command_applies_the_one_rule(place, capsys, name):
    """For any string, each of the five commands refuses it with the rule's message exactly
    when the rule does (for --dataset: when it is a name, not a path), and none writes outside
    <root>/<domain>/<name>."""
    try:
        dataset_name(name)
        valid = True
    except ValueError:
        valid = False
    before = files(place)
    run = place / "a" / "b" / "c" / "run"  # pretrain's --out, where the imported data trains
    allowed = [run, *(place / "root" / d / name for d in ("walker", "cheetah"))] if valid else []
    for command, argv in commands(name).items():
        if command in ("render", "pretrain") and _looks_like_path(name):
            continue  # a path, not a name
        code = main(argv)
        text = capsys.readouterr().err
        assert (DATASET_NAME_RULE in text) == (not valid), (command, name, text)
        assert code in ((0, 1) if valid else (1,)), (command, text)
        new = files(place) - before
        stray = [p for p in new if not any(p == a or a in p.parents for a in allowed)
                 and p not in {place / "root", *(place / "root" / d for d in
                                                 ("walker", "cheetah"))}]
        assert not stray, (command, name, stray)
    shutil.rmtree(place / "root", ignore_errors=True)
    shutil.rmtree(run, ignore_errors=True)
