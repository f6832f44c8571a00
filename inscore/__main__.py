"""``python -m inscore``: the ``inscore`` command (:func:`inscore.cli.main`)."""

import sys

from .cli.command import main

if __name__ == "__main__":
    sys.exit(main())
