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


# a space file is a few keys; a bigger one is not a space file (/dev/zero would never end)
MAX_SPACE_BYTES = 1 << 20


class SpaceError(ValueError):
    pass


class StorageError(ValueError):
    pass


def _number(v, integer=False):
    """A finite TOML number (not a bool, which Python counts as an int)."""
    kinds = (int,) if integer else (int, float)
    return isinstance(v, kinds) and not isinstance(v, bool) and math.isfinite(v)


def load_space(path):
    """The space file's ranges: {config key: {type, low, high, ...}}, checked so a bad entry
    names its key before any trial starts."""
    path = pathlib.Path(path)
    try:
        if not path.is_file():
            raise SpaceError(f"{path}: not a regular file")
        if path.stat().st_size > MAX_SPACE_BYTES:
            raise SpaceError(f"{path}: {path.stat().st_size} bytes, more than a space file's {MAX_SPACE_BYTES}")
        with open(path, "rb") as f:
            space = tomllib.load(f)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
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
        if kind == "categorical":
            choices = spec["choices"]
            if not (isinstance(choices, list) and choices):
                raise SpaceError(f"{where}: `choices` must be a non-empty list")
            if not all(isinstance(c, (str, bool)) or _number(c) for c in choices):
                raise SpaceError(f"{where}: `choices` must be finite numbers, strings or booleans")
            continue
        integer = kind == "int"
        for k in ("low", "high"):
            if not _number(spec[k], integer):
                raise SpaceError(f"{where}: `{k}` must be a finite {'integer' if integer else 'number'}, got {spec[k]!r}")
        if not spec["low"] < spec["high"]:
            raise SpaceError(f"{where}: needs low < high")
        if not isinstance(spec.get("log", False), bool):
            raise SpaceError(f"{where}: `log` must be true or false, got {spec['log']!r}")
        if "step" in spec and not (_number(spec["step"], integer) and spec["step"] > 0):
            raise SpaceError(f"{where}: `step` must be a finite {'integer' if integer else 'number'} > 0, got {spec['step']!r}")
        if spec.get("log") and spec["low"] <= 0:
            raise SpaceError(f"{where}: a log range needs low > 0")
        if spec.get("log") and "step" in spec and spec["step"] != 1:
            raise SpaceError(f"{where}: `log` and `step` cannot be combined")
    return space


def corners(space):
    """The space's extreme points: every key at its low, every key at its high, and each
    categorical choice (the others at their low), as {key: value}."""
    first = {k: s["choices"][0] if s["type"] == "categorical" else s["low"] for k, s in space.items()}
    last = {k: s["choices"][-1] if s["type"] == "categorical" else s["high"] for k, s in space.items()}
    out = [first, last]
    for k, s in space.items():
        out += [{**first, k: c} for c in (s["choices"][1:-1] if s["type"] == "categorical" else [])]
    return out


def set_args(fixed, values):
    """The `--set` arguments of a trial: the fixed overrides, then the drawn {key: value}."""
    return [x for s in [*fixed, *(f"{k}={toml_value(v)}" for k, v in values.items())] for x in ("--set", s)]


def check_space(path, space, bin, config, fixed=()):
    """Each corner of the space resolved by the binary against the base config and the fixed
    overrides `fixed` (`rollout` with no actions loads and validates the whole config), so an
    unknown key or a value out of its range is refused before the first trial, naming it."""
    for values in corners(space):
        sets = set_args(fixed, values)
        try:
            done = subprocess.run([bin, "rollout", "--config", config, *sets], stdin=subprocess.DEVNULL,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=120)
        except (OSError, subprocess.TimeoutExpired) as e:
            raise SpaceError(f"{bin}: {e}") from e
        if done.returncode != 0:
            why = done.stderr.strip().removeprefix("error: ")
            raise SpaceError(f"{path}: at {values}: {why}")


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
        sets = set_args(args.set, values)
        runs = [args.out / args.study / f"trial-{trial.number:04d}-s{s}" for s in range(args.seeds)]
        trial.set_user_attr("run_dirs", [str(r) for r in runs])
        for r in runs:
            # trial numbers are unique in the study: a directory there is some other run's
            if r.exists():
                raise RuntimeError(f"trial {trial.number}: {r} already exists: not this study's run, left as it is")
        runs[0].parent.mkdir(parents=True, exist_ok=True)
        logs = [open(r.parent / f"{r.name}.log", "w") for r in runs]
        procs = [
            subprocess.Popen([args.bin, "train", "--config", args.config, *sets, "--seed", str(s), "--out", str(r),
                              "--threads", "1", "--quiet"], stdout=log, stderr=subprocess.STDOUT)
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
        curves = [validation_curve(r) for r in runs]
        if not all(curves):
            raise RuntimeError(f"trial {trial.number}: no evaluation within the budget (train.total_steps below "
                               f"train.eval_every_steps?): nothing to score in {runs[0]}")
        finals = [c[-1][1] for c in curves]
        value = sum(finals) / len(finals)
        return value if math.isfinite(value) else float("inf")


def journal_path(url):
    """The file of a `journal:PATH` storage, else None."""
    return pathlib.Path(url[len("journal:"):]) if url.startswith("journal:") else None


def storage(url):
    """`journal:PATH` is a journal file (one file on a shared disk, no server); anything else
    Optuna's RDB URL (`sqlite:///sweep.db`, `postgresql://...`)."""
    path = journal_path(url)
    if path is not None:
        from optuna.storages.journal import JournalFileBackend

        if path.exists() and not path.is_file():
            raise StorageError(f"--storage {url}: {path} is not a regular file")
        if not path.parent.is_dir():
            raise StorageError(f"--storage {url}: no directory {path.parent}")
        return optuna.storages.JournalStorage(JournalFileBackend(str(path)))
    # workers started at once on a new database race to create its tables: the losers'
    # CREATE fails, and a moment later the tables are there
    for attempt in range(5):
        try:
            return optuna.storages.RDBStorage(url)
        except Exception:
            if attempt == 4:
                raise
            time.sleep(0.5 + attempt)


def storage_identity(url):
    """What names one storage whatever the working directory: a journal's absolute path, else
    the URL."""
    path = journal_path(url)
    return url if path is None else f"journal:{path.resolve()}"


def claim_study_dir(out, study, url):
    """OUT/STUDY/ belongs to the study of one storage: the first worker records it, and a
    worker of a study of the same name in another storage is refused (its trials' directories
    would collide with this study's runs)."""
    d = out / study
    d.mkdir(parents=True, exist_ok=True)
    marker = d / "storage.txt"
    me = storage_identity(url)
    try:
        with open(marker, "x") as f:
            f.write(me + "\n")
        return
    except FileExistsError:
        pass
    theirs = marker.read_text().strip()
    if theirs != me:
        raise StorageError(f"{d} holds the runs of study {study!r} in {theirs}: give another --out or --study")


def _terminate(signum, frame):
    # SIGTERM (a batch scheduler's, kill's) as Ctrl-C: the runs checkpoint, the trial is failed
    raise KeyboardInterrupt


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m excavator_rl.sweep", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 1)[1])
    ap.add_argument("--space", required=True, type=pathlib.Path, help="the space file (TOML)")
    ap.add_argument("--study", required=True, help="the study's name in the storage")
    ap.add_argument("--storage", required=True, help="journal:PATH, or an RDB URL (sqlite:///x.db, postgresql://...)")
    ap.add_argument("--trials", type=int, required=True, help="trials this worker runs")
    ap.add_argument("--config", default="td3_independent", help="the base config: a file or preset name")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="a config override of every trial, repeatable (as train --set): --set train.total_steps=50000")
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
    signal.signal(signal.SIGTERM, _terminate)
    try:
        space = load_space(args.space)
        check_space(args.space, space, args.bin, args.config, args.set)
        pruner = optuna.pruners.MedianPruner(n_startup_trials=2) if args.pruner == "median" else optuna.pruners.NopPruner()
        try:
            study = optuna.create_study(study_name=args.study, storage=storage(args.storage), direction="minimize",
                                        pruner=pruner, load_if_exists=True)
        except StorageError:
            raise
        except Exception as e:  # a bad URL, an unreadable or damaged journal, a database down
            raise StorageError(f"--storage {args.storage}: {type(e).__name__}: {e}") from e
        claim_study_dir(args.out, args.study, args.storage)
    except (SpaceError, StorageError) as e:
        ap.error(str(e))
    except KeyboardInterrupt:
        return 130
    try:
        study.optimize(Objective(args, space), n_trials=args.trials)
    except KeyboardInterrupt:
        print("interrupted: the running trial is marked failed; its runs checkpointed", file=sys.stderr)
        return 130
    best = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if best:
        b = study.best_trial
        print(f"best trial {b.number}: validation rmse {b.value:.3f} cm with {b.params}; runs {b.user_attrs['run_dirs']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
