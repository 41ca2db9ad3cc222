"""``drake-rtvs reproduce``: every RTVS table and figure of the thesis (Tables 3.1-3.4, Figs.
3.3-3.6), the same tables eye-in-hand, the random-start protocol and the demo, regenerated stage
by stage into one folder."""

from __future__ import annotations

from drake_base.reproduce import Stage


def stages(quick: bool) -> list[Stage]:
    """The stages in order; ``quick`` runs two cheap scenes, the method and DFVS, a short
    budget, for a first look in a few minutes."""
    bench = (["--scenes", "gallery_easy", "photo_wall", "--controllers", "rtvs", "dfvs",
              "--max-steps", "400", "--noise", "0.05"] if quick else [])
    arm = (["--scenes", "desk_panda_limit", "desk_ur5e_close", "--controllers", "rtvs",
            "--max-steps", "400"] if quick else ["--controllers", "rtvs", "rtvs-thesis", "dfvs",
                                                 "photovs"])
    protocol = (["--scenes", "gallery_easy", "lounge", "--starts", "2", "--controllers", "rtvs",
                 "--max-steps", "600"] if quick else ["--starts", "25", "--controllers", "rtvs"])
    # (the benchmarks' videos are left out of the results folder: `drake-rtvs benchmark`
    # writes them by default)
    return [Stage("rtvs", ("benchmark", "--out-dir", "{out}", "--no-videos", *bench),
                  "Tables 3.1-3.4, Figs. 3.3-3.6"),
            Stage("rtvs_eye_in_hand", ("benchmark", "--eye-in-hand", "--noise", "0",
                                       "--out-dir", "{out}", "--no-videos", *arm),
                  "the same tables with the camera on the arm"),
            Stage("rtvs_protocol", ("protocol", "--out-dir", "{out}", *protocol),
                  "convergence over random starts (Wilson intervals)"),
            Stage("rtvs_demo", ("demo", "--out-dir", "{out}"), "the RTVS demo")]

