"""Package discovery for natsynth's one import namespace.

The repository keeps its three libraries as top-level folders (``synth/``, ``mjcf_export/``,
``validate/``) beside the app (``natsynth/``), but they install *inside* natsynth: ``natsynth.synth``,
``natsynth.mjcf_export``, ``natsynth.validate``. Generic top-level names clash with other
distributions (configobj ships a top-level ``validate``). pyproject's ``packages.find`` cannot
prefix a folder's packages with a namespace, so the packages are found here, under every folder,
and nobody keeps a hand list that can miss one.
"""

from pathlib import Path

from setuptools import find_namespace_packages, find_packages, setup

# import name -> folder in the repository
ROOTS = {"natsynth": "natsynth", "natsynth.synth": "synth", "natsynth.mjcf_export": "mjcf_export",
         "natsynth.validate": "validate"}
EXAMPLES = "natsynth.examples"  # data only: the bundled specs, so a wheel user can run the README


def _packages() -> list[str]:
    out = []
    for name, folder in ROOTS.items():
        out += [name] + [f"{name}.{sub}" for sub in find_packages(folder)]
    return out


def _data_packages() -> list[str]:
    """The data-only folders inside the libraries (no __init__: the homotopy families' stored start
    sets), listed as packages so setuptools ships their files by name, not as a folder it warns
    it may stop including."""
    out = []
    for name, folder in ROOTS.items():
        out += [f"{name}.{sub}" for sub in find_namespace_packages(folder)
                if "__pycache__" not in sub and not Path(folder, *sub.split("."), "__init__.py").exists()]
    return out


def _example_packages() -> list[str]:
    """natsynth.examples and each subfolder of it (data folders, no __init__ needed)."""
    return [EXAMPLES] + [f"{EXAMPLES}.{sub}" for sub in find_namespace_packages("examples")
                         if "__pycache__" not in sub]


if __name__ == "__main__":  # setuptools runs this file as __main__; tests import it for the lists
    setup(packages=_packages() + _data_packages() + _example_packages(), package_dir={**ROOTS, EXAMPLES: "examples"},
          package_data={**{pkg: ["*.toml"] for pkg in _example_packages()},
                        **{pkg: ["*.npz"] for pkg in _data_packages()}})
