"""Two sweep workers on one storage (a journal file; PostgreSQL where CI starts one) share a
study: 4 tiny trials between them, each once, finished or pruned, with its run directories."""

import os
import pathlib
import signal
import subprocess
import sys
import time
import uuid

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


# An RDB for the shared-study test (CI starts a local PostgreSQL and sets it: .ci/postgres);
# without it that case is skipped, saying so
POSTGRES_URL = os.environ.get("EXCAVATOR_RL_TEST_POSTGRES_URL")


def journal_storage(tmp_path):
    journal = tmp_path / "journal.log"
    return f"journal:{journal}", optuna.storages.JournalStorage(JournalFileBackend(str(journal)))


def postgres_storage(tmp_path):
    if not POSTGRES_URL:
        pytest.skip("EXCAVATOR_RL_TEST_POSTGRES_URL is not set (CI sets it: .ci/postgres)")
    return POSTGRES_URL, POSTGRES_URL


@pytest.mark.parametrize("storage", [journal_storage, postgres_storage], ids=["journal", "postgresql"])
def test_two_workers_share_one_study(tmp_path, storage):
    url, handle = storage(tmp_path)
    study_name = f"t-{uuid.uuid4().hex[:12]}"  # a database outlives the test: a new study each run
    space = tmp_path / "space.toml"
    space.write_text(SPACE)
    base = tmp_path / "tiny.toml"
    base.write_text('base = "quick"\n[train]\ntotal_steps = 6144\nlearning_starts = 1000\neval_every_steps = 2048\n')
    cmd = [sys.executable, "-m", "excavator_rl.sweep", "--space", str(space), "--study", study_name, "--storage",
           url, "--trials", "2", "--config", str(base), "--seeds", "2", "--out",
           str(tmp_path / "runs"), "--bin", BIN, "--poll-s", "0.2"]
    workers = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for w in workers:
        out, err = w.communicate(timeout=300)
        assert w.returncode == 0, err
    study = optuna.load_study(study_name=study_name, storage=handle)
    states = {optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED}
    # each trial once, finished or pruned, each with its own run directories
    assert sorted(t.number for t in study.trials) == [0, 1, 2, 3]
    assert all(t.state in states for t in study.trials)
    dirs = [r for t in study.trials for r in t.user_attrs["run_dirs"]]
    assert len(set(dirs)) == len(dirs) == 8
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
    ('["agent.actor_adam.lr"]\ntype = "float"\nlow = "a"\nhigh = 1\n', "`low` must be a finite number"),
    ('["agent.actor_adam.lr"]\ntype = "float"\nlow = 0\nhigh = inf\n', "`high` must be a finite number"),
    ('["agent.batch_size"]\ntype = "int"\nlow = 1.5\nhigh = 9\n', "`low` must be a finite integer"),
    ('["agent.actor_adam.lr"]\ntype = "float"\nlow = 0\nhigh = 1\nlog = true\n', "log range needs low > 0"),
    ('["agent.actor_adam.lr"]\ntype = "float"\nlow = 1\nhigh = 2\nlog = "yes"\n', "`log` must be true or false"),
    ('["agent.actor_adam.lr"]\ntype = "float"\nlow = 1\nhigh = 2\nstep = 0\n', "`step` must be"),
    ('["agent.actor_adam.lr"]\ntype = "float"\nlow = 1\nhigh = 2\nstep = -0.5\n', "`step` must be"),
])
def test_a_bad_space_file_names_its_key(tmp_path, text, why):
    p = tmp_path / "space.toml"
    p.write_text(text)
    with pytest.raises(sweep.SpaceError, match=why):
        sweep.load_space(p)


def test_a_row_being_written_is_not_read(tmp_path):
    (tmp_path / "progress.csv").write_text("step,eval_val_rmse_cm\n10,\n20,3.5\n30,31")
    assert sweep.validation_curve(tmp_path) == [(20, 3.5)]


def sweep_cli(tmp_path, *extra, space=SPACE, storage=None, config=None, **kw):
    """The sweep as a user runs it, in tmp_path: a Popen (stdout, stderr piped)."""
    sp = tmp_path / "space.toml"
    if space is not None:
        sp.write_text(space)
    base = tmp_path / "tiny.toml"
    base.write_text(config or 'base = "quick"\n[train]\ntotal_steps = 3072\nlearning_starts = 1000\neval_every_steps = 1024\n')
    cmd = [sys.executable, "-m", "excavator_rl.sweep", "--space", str(sp), "--study", "t", "--storage",
           storage or f"journal:{tmp_path / 'journal.log'}", "--trials", "1", "--config", str(base),
           "--out", str(tmp_path / "runs"), "--bin", BIN, "--poll-s", "0.2", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.parametrize("space,storage,why", [
    ('["agent.nosuch"]\ntype = "int"\nlow = 1\nhigh = 2\n', None, "unknown field `nosuch`"),
    ('["train.total_steps"]\ntype = "int"\nlow = 0\nhigh = 2000\n', None, "total_steps] must be in"),
    (None, None, "not a regular file"),  # --space /dev/zero, below
    (SPACE, "journal:/dev/zero", "/dev/zero is not a regular file"),
    (SPACE, "journal:/no/such/dir/j.log", "no directory /no/such/dir"),
    (SPACE, "nosuchdb://x", "--storage nosuchdb://x"),
    (SPACE, "GARBAGE", "--storage"),
])
def test_a_bad_space_or_storage_is_refused_before_any_trial(tmp_path, space, storage, why):
    extra = ["--space", "/dev/zero"] if space is None else []
    if storage == "GARBAGE":
        (tmp_path / "bad.log").write_bytes(b"\x00\xffnot json\n{\n")
        storage = f"journal:{tmp_path / 'bad.log'}"
    w = sweep_cli(tmp_path, *extra, space=space, storage=storage)
    out, err = w.communicate(timeout=60)
    assert w.returncode == 2, err
    assert why in err and "Traceback" not in err, err
    assert not (tmp_path / "runs" / "t").exists() or not any((tmp_path / "runs" / "t").glob("trial-*"))


def test_one_study_name_in_two_storages_does_not_share_run_directories(tmp_path):
    w = sweep_cli(tmp_path)
    _, err = w.communicate(timeout=300)
    assert w.returncode == 0, err
    before = sorted(p.name for p in (tmp_path / "runs" / "t").iterdir())
    w = sweep_cli(tmp_path, storage=f"journal:{tmp_path / 'other.log'}")
    _, err = w.communicate(timeout=60)
    assert w.returncode == 2 and "holds the runs of study 't' in journal:" in err, err
    assert sorted(p.name for p in (tmp_path / "runs" / "t").iterdir()) == before


def _trains_in(path):
    """The pids of `train` processes whose command line names `path`."""
    pids = []
    for d in pathlib.Path("/proc").iterdir():
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"train" in cmd and any(str(path).encode() in c for c in cmd):
            pids.append(d.name)
    return pids


def test_sigterm_fails_the_trial_and_stops_its_runs(tmp_path):
    long = 'base = "quick"\n[train]\ntotal_steps = 2000000\nlearning_starts = 1000\neval_every_steps = 1024\n'
    w = sweep_cli(tmp_path, config=long)
    run = tmp_path / "runs" / "t" / "trial-0000-s0"
    deadline = time.monotonic() + 120
    while not (run / "checkpoint.safetensors").exists():
        assert time.monotonic() < deadline and w.poll() is None, w.communicate()[1]
        time.sleep(0.2)
    t0 = time.monotonic()
    w.send_signal(signal.SIGTERM)
    _, err = w.communicate(timeout=30)
    assert w.returncode == 130, err
    assert time.monotonic() - t0 < 5, "a worker ends within seconds of SIGTERM"
    assert _trains_in(run) == [], "no train process is left behind"
    study = optuna.load_study(study_name="t", storage=optuna.storages.JournalStorage(
        JournalFileBackend(str(tmp_path / "journal.log"))))
    assert [t.state for t in study.trials] == [optuna.trial.TrialState.FAIL]


def test_fixed_overrides_reach_every_trial_and_a_budget_without_evaluation_is_named(tmp_path):
    # --set applies to every trial (and is checked with the space's corners before the first)
    w = sweep_cli(tmp_path, "--set", "train.total_steps=2048", "--pruner", "none")
    out, err = w.communicate(timeout=120)
    assert w.returncode == 0, err
    run = tmp_path / "runs" / "t" / "trial-0000-s0"
    assert tomllib.loads((run / "config.toml").read_text())["train"]["total_steps"] == 2048
    (tmp_path / "x").mkdir()
    bad = sweep_cli(tmp_path / "x", "--set", "train.nosuch=1")
    _, err = bad.communicate(timeout=60)
    assert bad.returncode == 2 and "unknown field `nosuch`" in err, err
    # a budget below the first evaluation: the trial fails saying why (an IndexError before)
    (tmp_path / "y").mkdir()
    w = sweep_cli(tmp_path / "y", "--set", "train.total_steps=1500")
    _, err = w.communicate(timeout=120)
    assert "no evaluation within the budget" in err, err
