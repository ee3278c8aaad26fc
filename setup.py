"""Packaging details pyproject.toml cannot express: the top-level data folders participants/,
policies/ and protocols/ ship inside the wheel as chronos_py/_bundled/<kind>/."""

from setuptools import find_packages, setup

BUNDLED = ("participants", "policies", "protocols")

setup(
    packages=find_packages(include=["chronos_py", "chronos_py.*"])
    + [f"chronos_py._bundled.{k}" for k in BUNDLED],
    package_dir={f"chronos_py._bundled.{k}": k for k in BUNDLED},
    package_data={**{f"chronos_py._bundled.{k}": ["*.yaml", "*.json", "*.pt", "*.md"] for k in BUNDLED},
                  "chronos_py.console": ["static/*.html", "static/*.js", "static/*.css",
                                         "static/p/*.html", "static/p/*.js", "static/p/*.css"]},
    include_package_data=False,
)
