import sys

from vslog.cli import main

sys.exit(main())
