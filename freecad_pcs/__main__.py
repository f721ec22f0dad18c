import sys

from freecad_pcs.cli import main

sys.exit(main())
