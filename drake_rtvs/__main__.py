import sys

from drake_rtvs.cli import main

sys.exit(main())
