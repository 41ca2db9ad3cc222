"""Every control law by name: the one list the CLI, the run and the benchmark read."""

from __future__ import annotations

#: The controllers; ``rtvs`` is the method, the others the thesis's baselines (Table 3.2).
CONTROLLER_NAMES = ("rtvs", "dfvs", "deepmpcvs", "mpcnn", "photovs")

#: The benchmark's rows: each controller with the method's depth proxy, plus the RTVS depth
#: ablations (raw flow depth without eq. 3.7, and true depth as an oracle).
VARIANTS = {name: (name, "flow-normalised") for name in CONTROLLER_NAMES}
VARIANTS.update({"rtvs-raw": ("rtvs", "flow"), "rtvs-true": ("rtvs", "true")})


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
