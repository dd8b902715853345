"""``python -m evaluation.cli``: the same as ``aif-cmab``."""

import sys

from evaluation.cli.main import main

sys.exit(main())
