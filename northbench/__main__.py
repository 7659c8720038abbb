"""``python -m northbench`` is the ``northbench`` command."""

from northbench.compare.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
