"""``python -m app [FLAGS]``: the same as ``inscore dashboard [FLAGS]`` (:func:`app.dashboard.main`);
the router starts its workers this way."""

import sys

from app.dashboard import main

sys.exit(main())
