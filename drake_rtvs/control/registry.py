"""Every control law by name: the one list the CLI, the run and the benchmark read."""

from __future__ import annotations

#: The controllers; ``rtvs`` is the method, the others the thesis's baselines (Table 3.2).
CONTROLLER_NAMES = ("rtvs", "dfvs", "deepmpcvs", "mpcnn", "photovs")

#: The thesis's configuration of the loop: dense flow alone, the best DCEM sample applied, and
#: stopping at the first photometric error below the threshold.
THESIS = {"front_end": "flow", "dcem_velocity": "best", "settle_steps": 0}

#: The multi-view flow depth of the ``*-multiview`` rows: forgotten as the camera moves 5% of the
#: scene depth (``ServoOptions.depth_memory``).
MULTIVIEW_DEPTH_MEMORY = 0.05

#: The benchmark's rows, as ``ServoOptions`` fields: each controller with the defaults (coarse
#: phase on SIFT matches, DCEM's mean velocity, settling), the thesis's RTVS and DFVS, one row
#: per addition (``rtvs-no-coarse``: mean velocity, no coarse phase; ``rtvs-best``: coarse phase,
#: best sample; ``rtvs-orb``: the coarse phase on ORB instead of SIFT matches, a fifth of the
#: detection time; ``rtvs-multiview`` / ``dfvs-multiview``: the flow depth accumulated over the
#: recent steps instead of the last two images, which actuation noise corrupts; ``rtvs-precond``:
#: DCEM sampling and training in whitened velocity coordinates; ``rtvs-50hz``: both, and a
#: 0.02 s control period instead of 0.1 s, so a period of actuation noise moves the camera a
#: fifth as far), and the depth ablations (raw flow depth without eq. 3.7, true depth, an
#: oracle).
VARIANTS = {name: {"controller": name} for name in CONTROLLER_NAMES}
VARIANTS.update({
    "rtvs-thesis": {"controller": "rtvs", **THESIS},
    "rtvs-no-coarse": {"controller": "rtvs", "front_end": "flow"},
    "rtvs-best": {"controller": "rtvs", "dcem_velocity": "best"},
    "rtvs-orb": {"controller": "rtvs", "front_end": "orb-coarse"},
    "dfvs-thesis": {"controller": "dfvs", **THESIS},
    "rtvs-multiview": {"controller": "rtvs", "depth_memory": MULTIVIEW_DEPTH_MEMORY},
    "dfvs-multiview": {"controller": "dfvs", "depth_memory": MULTIVIEW_DEPTH_MEMORY},
    "rtvs-precond": {"controller": "rtvs", "dcem_precondition": True},
    "rtvs-50hz": {"controller": "rtvs", "dcem_precondition": True,
                  "depth_memory": MULTIVIEW_DEPTH_MEMORY, "dt": 0.02},
    "rtvs-raw": {"controller": "rtvs", "depth": "flow"},
    "rtvs-true": {"controller": "rtvs", "depth": "true"},
})


def law_class(name: str) -> type:
    """The class of controller ``name``."""
    if name not in CONTROLLER_NAMES:
        raise ValueError(f"unknown controller {name!r}; choose one of "
                         f"{', '.join(CONTROLLER_NAMES)}")
    from drake_rtvs.control import baselines, laws  # torch loads on demand (the CLI's --help)

    return {"rtvs": laws.RtvsLaw, "dfvs": laws.DfvsLaw, "deepmpcvs": baselines.HorizonMpcLaw,
            "mpcnn": baselines.MpcNnLaw, "photovs": baselines.PhotometricLaw}[name]


def make_law(name: str, *args, **kwargs):
    """The law ``name`` built with ``args`` (intrinsics, goal image, step scale, options)."""
    return law_class(name)(*args, **kwargs)
