"""quadlift: cooperative cable-suspended payload transport, MAVLink SITL and ground station."""

from pathlib import Path

__version__ = "0.1.0"

# sim/, gcs/ and mavlink_bridge/ sit beside this package in the repository and install inside
# it (pyproject.toml's package-dir). Run from a source checkout (python -m pytest, python -m
# quadlift from the repository root), this package is the checkout's own, so it finds those
# three subpackages in the folder above; installed, they are inside it and nothing is added.
_checkout = Path(__file__).resolve().parent.parent
if not (Path(__file__).parent / "sim").is_dir() and (_checkout / "sim" / "__init__.py").is_file():
    __path__.append(str(_checkout))  # noqa: F821 (a package's module-level __path__)
