"""The recorder process: `python -m agents.recorder --out DIR --config FILE [--meta JSON]
[--live-port N]`, started and fed by the launcher (see cpsnav.record.recorder_process)."""

import sys

from cpsnav.record.recorder_process import main

if __name__ == "__main__":
    sys.exit(main())
