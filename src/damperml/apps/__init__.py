"""The Hydra apps: ``damperml-simulate``, ``-features``, ``-train``, ``-evaluate``, ``-detect``
and ``damperml-demo``. All compose the one config tree ``conf/config.yaml``."""

from pathlib import Path

CONF_DIR = str(Path(__file__).resolve().parents[3] / "conf")
"""Absolute path of the repository's config root (the package is installed editable)."""
