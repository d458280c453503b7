"""The package list of the ``fourcnet`` distribution; everything else is in pyproject.toml.

The code packages are found by name. The top-level folder ``assets/`` is installed as the
package ``fourcnet_assets`` with its data folders as subpackages (pyproject.toml's
``package-dir`` maps the name to the folder; its ``package-data`` names the files).
pyproject.toml's own package discovery cannot list it: discovery reads folder names, and
this package's folder has another name.
"""

from setuptools import find_packages, setup

CODE = ("testbed", "planner", "predictor", "experiments")
ASSETS = "fourcnet_assets"
DATA = ("jackal", "worlds", "weights")

setup(
    packages=[
        *find_packages(include=[p for name in CODE for p in (name, f"{name}.*")]),
        ASSETS,
        *(f"{ASSETS}.{folder}" for folder in DATA),
    ]
)
