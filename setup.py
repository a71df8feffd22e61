from setuptools import setup

setup(cffi_modules=["pygard/_build.py:ffibuilder"])
