"""Suite-wide set-up: one BLAS thread per process (DESIGN §3: on these 2-core machines
OpenBLAS threading slows small matrix work down), set before numpy is first imported.

This file sits at the root, not in tests/: a tests/conftest.py would put tests/ on sys.path,
where tests/control/ would shadow the control package as a namespace package.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
