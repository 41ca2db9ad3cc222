"""Tables of an interrupted ``benchmark --cells`` run from its finished layouts, written by the
benchmark's own ``write_outputs``:
``python benchmarks/cell_benchmark_partial_tables.py OUT/cell_benchmark.parts DIR``."""

import json
import sys
from pathlib import Path

from drake_pickplace.reports.cell_benchmark import CellBenchmarkConfig, write_outputs


def main(parts: Path, out: Path) -> None:
    config = json.loads((parts / "config.json").read_text())
    files = sorted(p for p in parts.glob("*.json") if p.name != "config.json")
    if not files:
        raise SystemExit(f"{parts}: no finished layout")
    rows = [row for p in files for row in json.loads(p.read_text())]
    cells = list(dict.fromkeys(r["cell"] for r in rows))
    sizes = tuple(sorted({r["objects"] for r in rows}))
    write_outputs(rows, CellBenchmarkConfig(cells=cells, layouts=config["layouts"], sizes=sizes,
                                            executors=tuple(config["executors"]),
                                            seed=config["seed"]), out)
    print(f"{len(files)} layouts: " + ", ".join(p.stem for p in files))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit("usage: cell_benchmark_partial_tables.py PARTS_DIR OUT_DIR")
    out = Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    main(Path(sys.argv[1]), out)
