"""``python -m console.results [ARGS]``: the same as ``tactile-console results [ARGS]``.

An entry point beside ``__main__``: the report itself is ``console/runs/results.py``; this
module only hands its arguments to the command line (the composition root, which names the
simulation backend the report runs on).
"""
import sys

from console.cli import main

if __name__ == "__main__":
    sys.exit(main(["results", *sys.argv[1:]]))
