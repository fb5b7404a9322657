import sys

from g2nav_safe.cli import main

sys.exit(main())
