"""Test-wide settings.

Single-threaded BLAS: the designs solve many small dense problems, for which OpenBLAS threads
only contend on this 2-core machine (measured ~20x slower under load), and results stay
bit-identical across processes.
"""

import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).parent))
