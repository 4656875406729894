"""docs/identify.md's converter from a typical logger export: run on an export made from a
simulated 100 Hz log, it gives back that log (its boom, arm and bucket columns)."""

import csv
import math
import pathlib
import re
import subprocess

from _cli import BIN, ROOT


def converter():
    text = (ROOT / "docs" / "identify.md").read_text()
    return re.search(r"<!-- converter -->\n```python\n(.*?)```", text, re.S).group(1)


def test_the_docs_converter_gives_back_the_log(tmp_path, monkeypatch):
    log = tmp_path / "sim.csv"
    subprocess.run([BIN, "excite", "--config", "machines/logged_like", "--set", "env.control_dt_s=0.01",
                    "--out", str(log)], check=True, capture_output=True)
    with open(log) as f:
        rows = list(csv.DictReader(f))
    joints = ["boom", "arm", "bucket"]
    # the export: the command sent at a row's time is the one held over the next period
    with open(tmp_path / "export.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["Time"] + [f"{j}_{c}" for j in joints for c in ("angle_deg", "up_duty", "dn_duty")])
        for r, row in enumerate(rows):
            nxt = rows[r + 1] if r + 1 < len(rows) else None
            cells = [row["t_s"]]
            for j in joints:
                u = float(nxt[f"u_{j}"]) if nxt else 0.0
                cells += [math.degrees(float(row[f"q_{j}_rad"])), 100 * max(u, 0.0), 100 * max(-u, 0.0)]
            w.writerow(cells)
    monkeypatch.chdir(tmp_path)
    exec(converter(), {})
    with open(tmp_path / "log.csv") as f:
        back = list(csv.DictReader(f))
    assert len(back) == len(rows) - 1
    for got, want in zip(back, rows[1:]):
        assert got["t_s"] == want["t_s"]
        for j in joints:
            assert math.isclose(float(got[f"u_{j}"]), float(want[f"u_{j}"]), abs_tol=1e-12)
            assert math.isclose(float(got[f"q_{j}_rad"]), float(want[f"q_{j}_rad"]), abs_tol=1e-12)
