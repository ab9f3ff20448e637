"""``python -m damperml.tracking``: register models and move their aliases from a shell.

::

    python -m damperml.tracking register-best --experiment damperml-diagnosis
    python -m damperml.tracking register <run id> --alias challenger
    python -m damperml.tracking promote                 # challenger becomes champion

Each command is one call into :mod:`damperml.tracking.registry` (:func:`main`).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from omegaconf import OmegaConf

from damperml.tracking.registry import (
    CHALLENGER,
    CHAMPION,
    DIAGNOSIS_MODEL_NAME,
    promote,
    register_champion,
    register_model_version,
)
from damperml.tracking.store import check_tracking_uri, tracking_uri

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m damperml.tracking``: register models and move their aliases.

    Subcommands (tracking store ``--tracking-uri``, default ``MLFLOW_TRACKING_URI`` or
    ``sqlite:///<cwd>/mlflow.db``, the project's store when run from its root):

    * ``register-best --experiment E [--experiment F] [--name N] [--parent RUN_ID]
      [--dataset VERSION] [--alias A ...]``: the best training runs by validation become
      ``champion`` and ``challenger``, or the given aliases in rank order (``--alias
      challenger``: the best run of a retraining becomes the challenger, the champion stays)
      (:func:`register_champion`);
    * ``register RUN_ID_OR_URI [--name N] [--alias A ...]`` (:func:`register_model_version`);
    * ``promote [--name N] [--from challenger] [--to champion]`` (:func:`promote`).
    """
    parser = argparse.ArgumentParser(prog="python -m damperml.tracking",
                                     description="damperml model registry helpers")
    parser.add_argument("--tracking-uri", default=None)
    sub = parser.add_subparsers(dest="command", required=True)
    best = sub.add_parser("register-best", help="register the best runs by validation")
    best.add_argument("--experiment", action="append", required=True)
    best.add_argument("--name", default=DIAGNOSIS_MODEL_NAME)
    best.add_argument("--parent", default=None, help="only the jobs of this multirun parent")
    best.add_argument("--dataset", default=None,
                      help="only the runs trained on this dataset version (features.version)")
    best.add_argument("--alias", action="append", default=None,
                      help="aliases in rank order (default: champion, challenger); "
                           "--alias challenger registers only the best run, as challenger")
    reg = sub.add_parser("register", help="register one run's model")
    reg.add_argument("model", help="run id, runs:/<run id>/model or models:/...")
    reg.add_argument("--name", default=DIAGNOSIS_MODEL_NAME)
    reg.add_argument("--alias", action="append", default=[])
    pro = sub.add_parser("promote", help="move an alias (challenger -> champion)")
    pro.add_argument("--name", default=DIAGNOSIS_MODEL_NAME)
    pro.add_argument("--from", dest="from_alias", default=CHALLENGER)
    pro.add_argument("--to", dest="to_alias", default=CHAMPION)
    args = parser.parse_args(argv)
    # an explicit option wins over MLFLOW_TRACKING_URI, which wins over the default store
    uri = args.tracking_uri or tracking_uri(OmegaConf.create(
        {"tracking": {"uri": f"sqlite:///{os.path.abspath('mlflow.db')}"}}))
    check_tracking_uri(uri)
    try:
        return _command(args, uri)
    except ValueError as exc:  # a bad name or a refused choice: the reason, not a traceback
        print(f"python -m damperml.tracking {args.command}: {exc}", file=sys.stderr)
        return 2


def _command(args: argparse.Namespace, uri: str) -> int:
    """Run one parsed subcommand of :func:`main`."""
    if args.command == "register-best":
        out = register_champion(args.experiment, name=args.name, uri=uri,
                                parent_run_id=args.parent, dataset=args.dataset,
                                aliases=args.alias or (CHAMPION, CHALLENGER))
        for alias, mv in out.items():
            print(f"models:/{args.name}@{alias} -> version {mv.version} (run {mv.run_id})")
    elif args.command == "register":
        mv = register_model_version(args.model, args.name, aliases=args.alias, uri=uri)
        print(f"models:/{args.name}/{mv.version} (run {mv.run_id})"
              + "".join(f", @{a}" for a in args.alias))
    else:
        mv = promote(args.name, uri=uri, from_alias=args.from_alias, to_alias=args.to_alias)
        print(f"models:/{args.name}@{args.to_alias} -> version {mv.version} (run {mv.run_id})")
    return 0
