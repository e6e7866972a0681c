"""``python -m travrs``: the ``travrs`` command, for where the console script
is not on ``PATH`` (a ``pip install --user`` on a robot, a venv not
activated)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
