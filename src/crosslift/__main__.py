import sys

from crosslift.cli import main

sys.exit(main())
