import sys

from crosslift.__main__ import main

sys.exit(main())
