"""Package discovery for natsynth's one import namespace.

The repository keeps its three libraries as top-level folders (``synth/``, ``mjcf_export/``,
``validate/``) beside the app (``natsynth/``), but they install *inside* natsynth: ``natsynth.synth``,
``natsynth.mjcf_export``, ``natsynth.validate``. Generic top-level names clash with other
distributions (configobj ships a top-level ``validate``). pyproject's ``packages.find`` cannot
prefix a folder's packages with a namespace, so the packages are found here, under every folder,
and nobody keeps a hand list that can miss one.
"""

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


def _example_packages() -> list[str]:
    """natsynth.examples and each subfolder of it (data folders, no __init__ needed)."""
    return [EXAMPLES] + [f"{EXAMPLES}.{sub}" for sub in find_namespace_packages("examples")
                         if "__pycache__" not in sub]


if __name__ == "__main__":  # setuptools runs this file as __main__; tests import it for the lists
    setup(packages=_packages() + _example_packages(), package_dir={**ROOTS, EXAMPLES: "examples"},
          package_data={**{pkg: ["*.toml"] for pkg in _example_packages()},
                        "natsynth.synth.homotopy": ["data/*.npz"]})  # the families' stored start sets
