"""A run's TensorBoard event file read by TensorBoard's own reader: every progress.csv column
but the axes under its tag, with the values of progress.csv at the same steps; a resumed run
appends without repeating a step."""

import csv
import math
import subprocess

from _cli import BIN
from tensorboard.backend.event_processing import event_accumulator


def train(*args):
    subprocess.run([BIN, "train", "--quiet", *args], check=True, capture_output=True)


def tag(column):
    if column.startswith("eval_"):
        return "eval/" + column[5:]
    if column.startswith("r_") or column == "d_tip_m":
        return "reward/" + column
    return "perf/steps_per_s" if column == "steps_per_s" else "train/" + column


def check_against_progress(run):
    acc = event_accumulator.EventAccumulator(str(run), size_guidance={event_accumulator.SCALARS: 0})
    acc.Reload()
    with open(run / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    columns = [c for c in rows[0] if c not in ("step", "wall_s")]
    assert sorted(acc.Tags()["scalars"]) == sorted(tag(c) for c in columns)
    for c in columns:
        want = [(int(r["step"]), r[c]) for r in rows if r[c] != "" and math.isfinite(float(r[c]))]
        got = [(e.step, e.value) for e in acc.Scalars(tag(c))]
        assert [s for s, _ in got] == [s for s, _ in want], c
        for (_, g), (_, w) in zip(got, want):
            # progress.csv rounds to its decimals, the event holds an f32
            decimals = len(w.partition(".")[2])
            assert abs(g - float(w)) <= 0.5 * 10.0**-decimals + 1e-6 * abs(float(w)), c
    return rows


def test_event_file_has_progress_csv_under_its_tags_and_resume_does_not_repeat(tmp_path):
    run = tmp_path / "run"
    train("--config", "quick", "--set", "train.total_steps=12000", "--set", "train.eval_every_steps=4000",
          "--seed", "1", "--out", str(run))
    rows = check_against_progress(run)
    assert sum(r["eval_val_rmse_cm"] != "" for r in rows) >= 2
    train("--resume", str(run), "--total-steps", "16000")
    more = check_against_progress(run)
    assert len(more) > len(rows)
