import sys

from t2r_toolkit.cli import main

sys.exit(main())
