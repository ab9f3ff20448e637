"""What a run records of where it came from: the resolved config and the git commit.

The resolved config flattened into MLflow params (:func:`flatten_config`) and as YAML
(:func:`resolved_yaml`), interpolations resolved where possible; the commit of the damperml
code (:func:`git_commit`).
"""

from __future__ import annotations

import logging
import os
import subprocess
from collections.abc import Mapping
from typing import Any

from omegaconf import DictConfig, OmegaConf

from damperml.io import PROJECT_ROOT

__all__ = ["MAX_PARAM_LENGTH", "flatten_config", "git_commit", "resolved_yaml"]

log = logging.getLogger(__name__)

MAX_PARAM_LENGTH = 6000
"""MLflow's limit on the length of a param value [characters]."""


def _resolved_container(cfg: DictConfig) -> Any:
    """Resolve a config to plain containers; a value that cannot be resolved outside a Hydra
    job (``${hydra:...}`` under ``hydra.compose``) keeps its interpolation text."""
    try:
        return OmegaConf.to_container(cfg, resolve=True)
    except Exception as exc:  # noqa: BLE001 - resolve key by key below
        log.debug("config does not resolve as a whole (%s): resolving key by key", exc)
    out: dict[str, Any] = {}
    for key in cfg:
        try:
            node = cfg._get_node(key)
            value = cfg[key]
            out[key] = (
                _resolved_container(value)
                if isinstance(value, DictConfig)
                else (
                    OmegaConf.to_container(value, resolve=True)
                    if OmegaConf.is_config(value)
                    else value
                )
            )
        except Exception:  # noqa: BLE001
            out[key] = str(node._value()) if node is not None else None
    return out


def resolved_yaml(cfg: DictConfig) -> str:
    """The config as YAML with interpolations resolved where possible."""
    return OmegaConf.to_yaml(OmegaConf.create(_resolved_container(cfg)))


def flatten_config(cfg: Any, prefix: str = "") -> dict[str, str]:
    """Flatten a (resolved) config into ``{"a.b.c": "value"}`` for MLflow params.

    Lists become their string form; values longer than MLflow's 6000 characters are cut.
    The ``hydra`` node is left out.
    """
    if isinstance(cfg, DictConfig):
        cfg = _resolved_container(cfg)
    out: dict[str, str] = {}
    if isinstance(cfg, Mapping):
        for k, v in cfg.items():
            if not prefix and k == "hydra":
                continue
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, Mapping) and v:
                out.update(flatten_config(v, key))
            else:
                text = str(v)
                if len(text) > MAX_PARAM_LENGTH:
                    text = text[: MAX_PARAM_LENGTH - 3] + "..."
                out[key] = text
    return out


def git_commit(root: str | os.PathLike = PROJECT_ROOT) -> str | None:
    """HEAD commit of the git repository at ``root`` (suffix ``-dirty`` if modified), or None.

    Defaults to the repository of the damperml code, which may differ from ``paths.root_dir``
    (where data and the store live).
    """
    try:
        sha = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "-uno"],
            check=False,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{sha}-dirty" if dirty else sha or None
