"""``drake-pickplace reproduce``: every pick-and-place table and figure of the thesis (Tables
4.1-4.4, Figs. 4.2 and 4.4-4.8) and the demo, regenerated stage by stage into one folder."""

from __future__ import annotations

from drake_base.reproduce import Stage


def stages(robots: list[str], quick: bool) -> list[Stage]:
    """The stages in order; ``quick`` shrinks every size for a first look in a few minutes."""
    boxes = ["tabletop"] if quick else ["seed", "tabletop"]
    bench = (["--sizes", "4", "--layouts", "2", "--pairs", "3", "--sequencers", "euclidean",
              "delan", "--exact-max-objects", "4"] if quick else [])
    out = [
        Stage("ground_truth", ("dataset-benchmark", "--robots", *robots, "--out-dir", "{out}",
                               *(["--pairs", "6", "--starts", "1", "4", "--trajectory-pairs",
                                  "2"] if quick else [])),
              "ground truth: throughput, starts vs value, eq. 4.1 agreement"),
        Stage("value_function", ("value-benchmark", "--robots", *robots, "--out-dir", "{out}"),
              "Table 4.4, cost-matrix time, Fig. 4.2"),
        Stage("sequencer", ("sequence-benchmark", "--robots", *robots, "--out-dir", "{out}",
                            *(["--sizes", "4", "6", "10"] if quick else [])),
              "Table 4.3"),
        Stage("pick_and_place", ("benchmark", "--robots", *robots, "--boxes", *boxes,
                                 "--out-dir", "{out}", *bench),
              "Tables 4.1, 4.2, Figs. 4.5/4.6"),
    ]
    for robot in robots:
        runs = [f"{{root}}/pick_and_place/{{quick}}runs_{robot}_{box}.csv" for box in boxes]
        out.append(Stage(f"figures_{robot}", ("figures", "--robot", robot, "--runs", *runs,
                                              "--out-dir", "{out}",
                                              *(["--objects", "4"] if quick else [])),
                         f"Figs. 4.4, 4.7, 4.8 ({robot})"))
    out.append(Stage("demo", ("demo", "--out-dir", "{out}"), "the README demo"))
    return out

