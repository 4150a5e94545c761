import sys

from srcp_sb3.cli import main

sys.exit(main())
