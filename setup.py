"""The one compiled part: the encoder's sampling kernel (services/nets/_sampling.c).

Everything else is declared in pyproject.toml. -ffp-contract=off keeps the kernel's arithmetic to
the operations it writes out, which is what makes it equal torch's bit for bit.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "services.nets._sampling",
            sources=["services/nets/_sampling.c"],
            extra_compile_args=["-O3", "-ffp-contract=off", "-std=c11"],
        )
    ]
)
