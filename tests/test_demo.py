"""The README's main demo runs end to end: every row succeeds, tables and the replay are written."""

import csv
import subprocess
import sys

from drake_pickplace.execution.executors import EXECUTORS


def test_demo_writes_tables_and_replay_and_every_row_is_ok(tmp_path):
    out = tmp_path / "demo"
    run = subprocess.run([sys.executable, "-m", "drake_pickplace", "demo", "--out-dir", str(out)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    for name in ("demo_table.csv", "demo_table.md", "layout.yaml", "plan_delan_metric_ik.npz"):
        assert (out / name).is_file(), name
    html = (out / "replay_delan_metric_ik.html").read_text()
    assert "<html" in html.lower() and len(html) > 10_000
    with open(out / "demo_table.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * len(EXECUTORS)  # 2 sequencers x every executor
    assert all(row["status"] == "ok" for row in rows), [r for r in rows if r["status"] != "ok"]
    assert all(float(row["joint_arc_rad"]) > 0 for row in rows)
