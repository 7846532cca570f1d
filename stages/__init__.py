"""One thin script per DVC stage: `python -m stages.<name>`.

The stages' matrices are small (tens to hundreds of rows): multi-threaded BLAS spends more
time synchronising than computing on them (TP-ProMP's fit measured 7.2 s with OpenBLAS
threads vs 0.7 s single-threaded on 2 cores), so BLAS runs single-threaded unless the user
sets it. This must happen before numpy is imported, hence here.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
