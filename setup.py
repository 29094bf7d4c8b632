"""Package list for setuptools (the rest of the metadata is in pyproject.toml)."""
from setuptools import find_packages, setup

# conf/ is not under pipeline/, so a find in pyproject.toml cannot map it; the wheel carries it as pipeline/conf.
setup(packages=find_packages(include=["pipeline*", "analysis*"]) + ["pipeline.conf"],
      package_dir={"pipeline.conf": "conf"})
