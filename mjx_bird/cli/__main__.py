import sys

from mjx_bird.cli import main

sys.exit(main())
