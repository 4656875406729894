"""Two sweep workers on one journal-file storage share a study: 4 tiny trials between them,
each finished or pruned, each with its run directories."""

import pathlib
import subprocess
import sys

import optuna
import pytest
from _cli import BIN

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib
from optuna.storages.journal import JournalFileBackend

from excavator_rl import sweep

SPACE = """
["agent.actor_adam.lr"]
type = "float"
low = 1e-4
high = 1e-2
log = true
["agent.batch_size"]
type = "categorical"
choices = [32, 64]
"""


def test_two_workers_share_one_journal_study(tmp_path):
    space = tmp_path / "space.toml"
    space.write_text(SPACE)
    journal = tmp_path / "journal.log"
    base = tmp_path / "tiny.toml"
    base.write_text('base = "quick"\n[train]\ntotal_steps = 6144\nlearning_starts = 1000\neval_every_steps = 2048\n')
    cmd = [sys.executable, "-m", "excavator_rl.sweep", "--space", str(space), "--study", "t", "--storage",
           f"journal:{journal}", "--trials", "2", "--config", str(base), "--seeds", "2", "--out",
           str(tmp_path / "runs"), "--bin", BIN, "--poll-s", "0.2"]
    workers = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for w in workers:
        out, err = w.communicate(timeout=300)
        assert w.returncode == 0, err
    study = optuna.load_study(study_name="t", storage=optuna.storages.JournalStorage(JournalFileBackend(str(journal))))
    states = {optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED}
    assert len(study.trials) == 4 and all(t.state in states for t in study.trials)
    for t in study.trials:
        runs = [pathlib.Path(r) for r in t.user_attrs["run_dirs"]]
        assert len(runs) == 2 and all((r / "progress.csv").exists() for r in runs)
        assert t.intermediate_values, "each trial reports its evaluations"
        if t.state == optuna.trial.TrialState.COMPLETE:
            assert t.value > 0 and all((r / "final.safetensors").exists() for r in runs)
            cfg = tomllib.loads((runs[0] / "config.toml").read_text())
            assert cfg["agent"]["actor_adam"]["lr"] == t.params["agent.actor_adam.lr"]


@pytest.mark.parametrize("text,why", [
    ('["lr"]\ntype = "float"\nlow = 1\nhigh = 2\n', "section.key"),
    ('["agent.actor_adam.lr"]\ntype = "gauss"\n', "`type` must be one of"),
    ('["agent.actor_adam.lr"]\ntype = "float"\nlow = 1\n', "float needs low, high"),
    ('["agent.actor_adam.lr"]\ntype = "float"\nlow = 2\nhigh = 1\n', "low < high"),
    ('["agent.batch_size"]\ntype = "categorical"\nchoices = []\n', "non-empty list"),
])
def test_a_bad_space_file_names_its_key(tmp_path, text, why):
    p = tmp_path / "space.toml"
    p.write_text(text)
    with pytest.raises(sweep.SpaceError, match=why):
        sweep.load_space(p)


def test_a_row_being_written_is_not_read(tmp_path):
    (tmp_path / "progress.csv").write_text("step,eval_val_rmse_cm\n10,\n20,3.5\n30,31")
    assert sweep.validation_curve(tmp_path) == [(20, 3.5)]
