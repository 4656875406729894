"""Hyper-parameter sweeps on Optuna: each trial draws `--set` values from a space file, trains
with `excavator-rl train` (one run per seed, side by side), reports the validation rmse of
every evaluation so Optuna's pruner can stop it early, and records its run directories.

    pip install './python[sweep]'
    python -m excavator_rl.sweep --space space.toml --study lr --storage journal:sweep.log \\
        --trials 20 --config td3_independent --seeds 2

Several workers (processes, machines, Slurm array tasks) given the same `--study` and
`--storage` share one study: that is Optuna's own mechanism, nothing here schedules. The
space file maps config keys to ranges:

    ["agent.actor_adam.lr"]
    type = "float"          # float | int | categorical
    low = 1e-4
    high = 3e-3
    log = true              # optional; `step` too, for float and int
    ["agent.batch_size"]
    type = "categorical"
    choices = [64, 128, 256]

The objective is the mean over seeds of the final `eval_val_rmse_cm` (paths drawn like the
training targets, never the shipped ones), to be minimised.
"""

import argparse
import csv
import io
import json
import math
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

import optuna

KINDS = {"float": ("low", "high"), "int": ("low", "high"), "categorical": ("choices",)}
OPTIONAL = {"float": ("log", "step"), "int": ("log", "step"), "categorical": ()}
VALIDATION = "eval_val_rmse_cm"


class SpaceError(ValueError):
    pass


def load_space(path):
    """The space file's ranges: {config key: {type, low, high, ...}}, checked so a bad entry
    names its key before any trial starts."""
    try:
        with open(path, "rb") as f:
            space = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise SpaceError(f"{path}: {e}") from e
    if not space:
        raise SpaceError(f"{path}: no parameters")
    for key, spec in space.items():
        where = f"{path}: [{key!r}]"
        if "." not in key:
            raise SpaceError(f"{where}: expected a config key `section.key`")
        if not isinstance(spec, dict) or spec.get("type") not in KINDS:
            raise SpaceError(f"{where}: `type` must be one of {', '.join(KINDS)}")
        kind = spec["type"]
        missing = [k for k in KINDS[kind] if k not in spec]
        unknown = sorted(set(spec) - {"type", *KINDS[kind], *OPTIONAL[kind]})
        if missing or unknown:
            raise SpaceError(f"{where}: {kind} needs {', '.join(KINDS[kind])}" + (f"; unknown {unknown}" if unknown else ""))
        if kind == "categorical" and not (isinstance(spec["choices"], list) and spec["choices"]):
            raise SpaceError(f"{where}: `choices` must be a non-empty list")
        if kind != "categorical" and not spec["low"] < spec["high"]:
            raise SpaceError(f"{where}: needs low < high")
    return space


def suggest(trial, space):
    """One value per key, as Optuna's suggest_* draws them."""
    values = {}
    for key, spec in space.items():
        kind = spec["type"]
        if kind == "categorical":
            values[key] = trial.suggest_categorical(key, spec["choices"])
        elif kind == "int":
            values[key] = trial.suggest_int(key, spec["low"], spec["high"], step=spec.get("step", 1),
                                            log=spec.get("log", False))
        else:
            values[key] = trial.suggest_float(key, spec["low"], spec["high"], step=spec.get("step"),
                                              log=spec.get("log", False))
    return values


def toml_value(v):
    """A value as `--set` takes it (TOML): strings quoted."""
    return json.dumps(v) if isinstance(v, str) else repr(v).lower() if isinstance(v, bool) else repr(v)


def validation_curve(run):
    """(step, validation rmse) of a run's evaluation rows so far (a row still being written,
    without its newline, is left for the next look)."""
    try:
        text = (run / "progress.csv").read_text()
    except OSError:
        return []
    whole = text[: text.rfind("\n") + 1]
    rows = csv.DictReader(io.StringIO(whole))
    return [(int(r["step"]), float(r[VALIDATION])) for r in rows if r.get(VALIDATION)]


def stop(procs):
    """Ctrl-C the runs (each checkpoints and exits 130), then wait for them."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        p.wait()


class Objective:
    def __init__(self, args, space):
        self.args, self.space = args, space

    def __call__(self, trial):
        args = self.args
        values = suggest(trial, self.space)
        sets = [x for k, v in values.items() for x in ("--set", f"{k}={toml_value(v)}")]
        runs = [args.out / args.study / f"trial-{trial.number:04d}-s{s}" for s in range(args.seeds)]
        trial.set_user_attr("run_dirs", [str(r) for r in runs])
        runs[0].parent.mkdir(parents=True, exist_ok=True)
        logs = [open(r.parent / f"{r.name}.log", "w") for r in runs]
        procs = [
            subprocess.Popen([args.bin, "train", "--config", args.config, *sets, "--seed", str(s), "--out", str(r),
                              "--force", "--threads", "1", "--quiet"], stdout=log, stderr=subprocess.STDOUT)
            for s, (r, log) in enumerate(zip(runs, logs))
        ]
        reported = -1
        try:
            while True:
                done = all(p.poll() is not None for p in procs)
                curves = [validation_curve(r) for r in runs]
                # the evaluations every run has reached, in step order, averaged over seeds
                for i in range(min(len(c) for c in curves)):
                    step = curves[0][i][0]
                    if step > reported:
                        trial.report(sum(c[i][1] for c in curves) / len(curves), step)
                        reported = step
                        if trial.should_prune():
                            stop(procs)
                            raise optuna.TrialPruned()
                if done:
                    break
                time.sleep(args.poll_s)
        except BaseException:
            stop(procs)
            raise
        finally:
            for log in logs:
                log.close()
        for r, p in zip(runs, procs):
            if p.returncode != 0:
                log = (r.parent / f"{r.name}.log").read_text().strip().splitlines()
                raise RuntimeError(f"trial {trial.number}: train exited {p.returncode} in {r}: {' / '.join(log[-3:])}")
        # the shipped paths' figures beside the objective, for the record (not optimised)
        for task in ("linear", "slope"):
            results = [x for r in runs for x in json.loads((r / "eval.json").read_text())["results"]]
            rmse = [x["rmse_cm"] for x in results if x["trajectory"].startswith(task)]
            trial.set_user_attr(f"{task}_rmse_cm", sum(rmse) / len(rmse))
        finals = [validation_curve(r)[-1][1] for r in runs]
        value = sum(finals) / len(finals)
        return value if math.isfinite(value) else float("inf")


def storage(url):
    """`journal:PATH` is a journal file (one file on a shared disk, no server); anything else
    Optuna's RDB URL (`sqlite:///sweep.db`, `postgresql://...`)."""
    if url.startswith("journal:"):
        from optuna.storages.journal import JournalFileBackend

        return optuna.storages.JournalStorage(JournalFileBackend(url[len("journal:"):]))
    return url


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m excavator_rl.sweep", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("--space", required=True, type=pathlib.Path, help="the space file (TOML)")
    ap.add_argument("--study", required=True, help="the study's name in the storage")
    ap.add_argument("--storage", required=True, help="journal:PATH, or an RDB URL (sqlite:///x.db, postgresql://...)")
    ap.add_argument("--trials", type=int, required=True, help="trials this worker runs")
    ap.add_argument("--config", default="td3_independent", help="the base config: a file or preset name")
    ap.add_argument("--seeds", type=int, default=1, help="seeds 0..K-1 per trial, trained side by side, averaged")
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/sweeps"), help="run directories go to OUT/STUDY/")
    ap.add_argument("--pruner", choices=["median", "none"], default="median",
                    help="median: stop a trial whose rmse is above the median of earlier ones at the same step")
    ap.add_argument("--bin", default=os.environ.get("EXCAVATOR_RL_BIN") or shutil.which("excavator-rl"),
                    help="the excavator-rl binary (default: $EXCAVATOR_RL_BIN, else on PATH)")
    ap.add_argument("--poll-s", type=float, default=1.0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if not args.bin:
        ap.error("excavator-rl is not on PATH: install it (cargo install --locked --path .) or give --bin")
    if args.trials < 1 or args.seeds < 1:
        ap.error("--trials and --seeds must be >= 1")
    try:
        space = load_space(args.space)
    except SpaceError as e:
        ap.error(str(e))
    pruner = optuna.pruners.MedianPruner(n_startup_trials=2) if args.pruner == "median" else optuna.pruners.NopPruner()
    study = optuna.create_study(study_name=args.study, storage=storage(args.storage), direction="minimize",
                                pruner=pruner, load_if_exists=True)
    study.optimize(Objective(args, space), n_trials=args.trials)
    best = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if best:
        b = study.best_trial
        print(f"best trial {b.number}: validation rmse {b.value:.3f} cm with {b.params}; runs {b.user_attrs['run_dirs']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
