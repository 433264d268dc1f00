"""Free flight from rest at the perch (Figs. 12-14, 18a): the main job.

python experiments/fly.py --seconds 60 --out runs/fly
"""

import sys

from mjx_bird.cli import main

if __name__ == "__main__":
    sys.exit(main(["fly", *sys.argv[1:]]))
