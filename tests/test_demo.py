"""The main demo runs end to end: every row succeeds, tables and the replay are written."""

import base64
import csv
import re
import subprocess
import sys

import pytest
from test_cell_planning import POST_CELL

from drake_pickplace.execution.executors import EXECUTORS


@pytest.mark.slow
def test_demo_writes_tables_and_replay_and_every_row_is_ok(tmp_path):
    out = tmp_path / "demo"
    cell = tmp_path / "post.yaml"  # one object past a post: the demo's cell part, quickly
    cell.write_text(POST_CELL)
    # in a process of its own, as a user runs it: OMPL (the oracle's AORRTC) draws from one
    # process-wide generator, so in the test worker its paths would depend on earlier tests
    done = subprocess.run([sys.executable, "-m", "drake_pickplace", "demo", "--out-dir",
                           str(out), "--cell", str(cell)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    for name in ("demo_table.csv", "demo_table.md", "layout.yaml", "plan_delan_metric_ik.npz"):
        assert (out / name).is_file(), name
    html = (out / "replay_delan_metric_ik.html").read_text()
    assert "<html" in html.lower()
    # the recorded scene (base64 msgpack) holds all 21 targets, the depot last, and the path
    scene = b"".join(base64.b64decode(blob)
                     for blob in re.findall(r"base64,([A-Za-z0-9+/=]+)", html))
    for name in ("000_pick", "019_place", "020_depot", "/path"):
        assert name.encode() in scene, name
    with open(out / "demo_table.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * len(EXECUTORS)  # 2 sequencers x every executor
    assert all(row["status"] == "ok" for row in rows), [r for r in rows if r["status"] != "ok"]
    assert all(float(row["joint_arc_rad"]) > 0 for row in rows)
    # the second part: the method in a shipped cell against the collision-aware oracle
    with open(out / "cell_table.csv", newline="") as f:
        cell_rows = {row["executor"]: row for row in csv.DictReader(f)}
    assert set(cell_rows) == {"metric-ik", "oracle"}
    assert all(row["status"] == "arrived" for row in cell_rows.values())
    assert all(float(row["min_clearance_mm"]) > 0 for row in cell_rows.values())
    assert float(cell_rows["metric-ik"]["vs_oracle"]) > 0  # measured against the oracle
    assert "<html" in (out / "replay_cell_metric_ik.html").read_text().lower()
