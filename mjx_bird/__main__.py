"""``python -m mjx_bird``: the command line, as ``mjx-bird``."""

import sys

from mjx_bird.cli import main

sys.exit(main())
