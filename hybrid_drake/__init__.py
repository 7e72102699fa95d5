"""hybrid-drake: hybrid driving-stepping-jumping control of a wheeled quadruped on Drake.

Importing the package pins BLAS to one thread (DESIGN.md): the controller's products are small,
and a threaded BLAS on a loaded 2-core machine stalls them for milliseconds (measured: the WBIC's
22x22 Cholesky inverse took 3.4 ms instead of 0.2 ms). A value already in the environment wins;
if numpy was imported before us, threadpoolctl limits the loaded BLAS instead.
"""

import os
import sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
if "numpy" in sys.modules:
    from threadpoolctl import threadpool_limits

    threadpool_limits(int(os.environ["OPENBLAS_NUM_THREADS"]))
