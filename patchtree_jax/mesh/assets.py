"""Bundled object meshes: ``assets/<name>.ply`` written by ``assets/generate_assets.py``."""

from __future__ import annotations

from pathlib import Path

from patchtree_jax.errors import MeshError

ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"

ASSET_NAMES: tuple[str, ...] = (
    "pebble",
    "potato",
    "mouse",
    "bottle",
    "mug",
    "cup",
    "screwdriver_handle",
    "sphere",
    "ellipsoid",
    "cylinder",
    "cube",
    "torus",
)


def asset_path(name: str) -> Path:
    """Path of the bundled mesh ``name`` (one of :data:`ASSET_NAMES`, with or without ``.ply``).

    Raises:
        MeshError: unknown name, or the file is missing (run ``python assets/generate_assets.py``).
    """
    stem = Path(name).stem if name.endswith(".ply") else name
    if stem not in ASSET_NAMES:
        raise MeshError(f"unknown bundled object {name!r}; choose one of {', '.join(ASSET_NAMES)}")
    path = ASSETS_DIR / f"{stem}.ply"
    if not path.is_file():
        raise MeshError("bundled mesh missing; run python assets/generate_assets.py", str(path))
    return path
