"""``python -m psp_opt.cli``: the ``psp`` command."""

import sys

from psp_opt.cli.app import main

sys.exit(main())
