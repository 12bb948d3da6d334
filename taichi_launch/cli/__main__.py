"""``python -m taichi_launch.cli``: the ``taichi-launch`` command."""

import sys

from taichi_launch.cli.main import main

sys.exit(main())
