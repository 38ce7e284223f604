"""Build hook for the optional compiled kernels (everything else lives in pyproject.toml).

``ltlshield._kernels`` is a small C extension (Python's buffer protocol only, no numpy C API)
that fuses the max over actions into the solver's Gauss-Seidel sweeps; ``ltlshield._growth``
another one with the incremental re-synthesis' breadth-first searches (product growth,
reachable set). They are optional, as
MarkupSafe's speedups are: without a C compiler the build skips it with a warning and the
solvers use their numpy paths (ltlshield/solve/native.py). ``ltlshield._online`` (same rules)
holds the online skip test's kernels (backward depth, the exact finite-horizon check);
``ltlshield._jsonio`` (same rules; loaded by ltlshield/jsonio.py) the byte kernels of large
counts.json and shield.json files.
"""

from setuptools import Extension, setup

HEADERS = ["ltlshield/_buffers.h", "ltlshield/_ranked.h"]  # buffer checks; ranked keys

setup(
    ext_modules=[
        Extension("ltlshield._kernels", ["ltlshield/_kernels.c"], depends=HEADERS, optional=True),
        Extension("ltlshield._online", ["ltlshield/_online.c"], depends=HEADERS, optional=True),
        Extension("ltlshield._growth", ["ltlshield/_growth.c"], depends=HEADERS, optional=True),
        Extension("ltlshield._jsonio", ["ltlshield/_jsonio.c"], depends=HEADERS, optional=True),
    ]
)
