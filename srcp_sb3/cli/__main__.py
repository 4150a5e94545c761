"""``python -m srcp_sb3.cli``, as when the CLI was one module (``python -m srcp_sb3`` too)."""

import sys

from . import main

sys.exit(main())
