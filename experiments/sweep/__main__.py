import sys

from experiments.sweep import main

sys.exit(main())
