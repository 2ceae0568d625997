"""Build of the optional C extension (everything else is in pyproject.toml).

drake_polish/feedback/_pmdrnn_lanes.c is the PMDRNN training kernel (8 sequences in
lockstep, one AVX register; see its header). It is optional: where no C compiler is found,
or the compiler rejects the flags, the package installs without it and training uses the
numba kernel (drake_polish/feedback/pmdrnn_kernel.py). -march=native: the library is built
on, and for, the machine that installs the package (`pip install -e .`).
"""

import sys

from setuptools import Extension, setup

flags, link = ["-O3", "-std=gnu11"], []
if sys.platform != "win32":
    flags += ["-march=native", "-pthread"]
    link += ["-pthread"]

setup(
    ext_modules=[
        Extension(
            "drake_polish.feedback._pmdrnn_lanes",
            sources=["drake_polish/feedback/_pmdrnn_lanes.c"],
            extra_compile_args=flags,
            extra_link_args=link,
            optional=True,
        )
    ]
)
