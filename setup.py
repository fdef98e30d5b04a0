"""Package layout: the top-level folders install under the one import name `iiw`.

server/ -> iiw.server, pipelines/ -> iiw.pipelines, web/ -> iiw.web (data), alembic/ -> iiw.migrations, so that
nothing generic such as `server` lands in site-packages. `iiw` itself is a namespace package with no folder.
"""

from setuptools import find_namespace_packages, setup

FOLDERS = {"iiw.server": "server", "iiw.pipelines": "pipelines", "iiw.web": "web", "iiw.migrations": "alembic"}


def packages() -> list[str]:
    names = []
    for package, folder in FOLDERS.items():
        names.append(package)
        names += [
            f"{package}.{sub}"
            for sub in find_namespace_packages(where=folder, exclude=["__pycache__*", "*.__pycache__*"])
        ]
    return names


setup(packages=packages(), package_dir=FOLDERS)
