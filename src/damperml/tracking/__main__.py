"""``python -m damperml.tracking``: the model-registry command line (:func:`damperml.tracking.main`)."""

from damperml.tracking import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
