import sys

from drake_pickplace.cli import main

sys.exit(main())
