"""Package list: server and pipelines, plus web/ and alembic/ shipped as the data packages iiw_web and iiw_alembic."""
from setuptools import find_packages, setup

DATA_PACKAGES = {"iiw_web": "web", "iiw_alembic": "alembic", "iiw_alembic.versions": "alembic/versions"}

setup(
    packages=find_packages(include=["server", "server.*", "pipelines", "pipelines.*"]) + list(DATA_PACKAGES),
    package_dir=DATA_PACKAGES,
)
