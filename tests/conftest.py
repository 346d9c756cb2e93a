"""Suite-wide set-up: one BLAS thread per process (DESIGN §3: on these 2-core machines
OpenBLAS threading slows small matrix work down), set before numpy is first imported."""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
