import sys

from sim.cli import main

# guarded: spawned worker processes (run.workers, study pools) import the main module
if __name__ == "__main__":
    sys.exit(main())
