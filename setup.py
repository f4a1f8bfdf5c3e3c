"""Builds the native kinematics kernels (cffi, API mode) during the normal `pip install`.

Everything else about the package is in pyproject.toml. The extension is optional: without a working
C compiler the install still succeeds and runtime.kinematics runs on its numpy reference (it warns
once when the native backend is first asked for).
"""
import sys

from setuptools import setup
from setuptools.command.build_ext import build_ext


class OptionalBuildExt(build_ext):
    """build_ext that reports a failed compile instead of failing the install."""

    def run(self):
        try:
            super().run()
        except Exception as exc:  # no compiler at all, or a toolchain error before any extension
            self._skip(exc)

    def build_extension(self, ext):
        try:
            super().build_extension(ext)
        except Exception as exc:  # CompileError, LinkError, missing headers
            self._skip(exc)

    @staticmethod
    def _skip(exc):
        print(f"warning: native kinematics kernels not built ({exc}); the numpy reference will be used",
              file=sys.stderr)


setup(cffi_modules=["native/build_fk.py:ffibuilder"], cmdclass={"build_ext": OptionalBuildExt})
