"""Test tree mirroring src/crosslift/; shared helpers (synthetic.py) live beside this file."""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
