"""The project's data as the package ``drake_planning_models`` (pyproject.toml maps it here).

Robot registry and descriptions, trained value networks, servoing scenes and ground-truth
datasets; code finds them through :data:`drake_base.packages.MODELS_DIR`, Drake as
``package://drake_planning_models/...``.
"""
