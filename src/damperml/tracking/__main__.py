"""``python -m damperml.tracking``: the model-registry command line (:mod:`damperml.tracking.cli`)."""

from damperml.tracking.cli import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
