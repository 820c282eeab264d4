"""A robot description as bytes: its TOML and every MJCF file it needs.

Workers of a cluster need not share the client's file system, so the client reads the
robot's TOML, its MJCF and scene, and the files they include or load (``file=``
attributes: includes, meshes, textures, height fields), and sends those bytes with every
task. A worker writes them once into a private temporary folder and loads the
:class:`~fpca_robot.robot.config.RobotConfig` from there (cached per process by digest).
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from fpca_robot.errors import ConfigError

if TYPE_CHECKING:
    from fpca_robot.robot.config import RobotConfig

__all__ = ["RobotBundle", "bundle_robot", "load_bundle"]

_ASSET_DIRS = ("meshdir", "texturedir", "assetdir")


@dataclass(frozen=True)
class RobotBundle:
    """A robot description that travels: names and bytes, no paths of the client.

    Attributes:
        name: the robot's name (``"op3"``).
        source: the TOML file on the client (for messages only).
        toml: the TOML file's bytes.
        mjcf: the robot's MJCF, relative to the bundle's file root.
        scene: the scene MJCF, relative to the root, or ``None``.
        files: ``(relative path, bytes)`` of every MJCF file and asset, sorted by path.
    """

    name: str
    source: str
    toml: bytes
    mjcf: str
    scene: str | None
    files: tuple[tuple[str, bytes], ...]

    @property
    def digest(self) -> str:
        """SHA-256 over the TOML and every file (names and bytes)."""
        h = hashlib.sha256()
        for label, data in (("toml", self.toml), ("mjcf", self.mjcf.encode()),
                            ("scene", (self.scene or "").encode()), *self.files):
            h.update(label.encode("utf-8") + b"\0" + len(data).to_bytes(8, "little") + data)
        return h.hexdigest()

    @property
    def size(self) -> int:
        """Bytes of the TOML and the files."""
        return len(self.toml) + sum(len(data) for _, data in self.files)


def _references(xml_path: Path, model_dir: Path) -> list[Path]:
    """Files an MJCF file names (includes and assets) that exist, resolved to paths."""
    try:
        root = ET.parse(xml_path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise ConfigError(f"{xml_path}: cannot read the MJCF: {exc}") from None
    compiler = root.find("compiler")
    dirs = {key: "" if compiler is None else compiler.get(key, "") for key in _ASSET_DIRS}
    found: list[Path] = []
    for element in root.iter():
        ref = element.get("file")
        if not ref:
            continue
        ref_path = Path(ref)
        if ref_path.is_absolute():
            raise ConfigError(f"{xml_path}: {element.tag} file {ref!r} is an absolute path; "
                              "name it relative to the MJCF so it can be sent to workers")
        sub = dirs["meshdir"] or dirs["assetdir"]
        if element.tag in ("texture", "hfield"):
            sub = dirs["texturedir"] or dirs["assetdir"]
        candidates = [model_dir / sub / ref_path, xml_path.parent / ref_path,
                      model_dir / ref_path]
        for cand in candidates:
            if cand.is_file():
                found.append(cand.resolve())
                break
        else:
            raise ConfigError(f"{xml_path}: {element.tag} file {ref!r} not found")
    return found


def _collect(mjcf_files: list[Path]) -> list[Path]:
    """The MJCF files and everything they reference, recursively (each file once)."""
    seen: dict[Path, None] = {}
    stack = [p.resolve() for p in mjcf_files]
    while stack:
        path = stack.pop()
        if path in seen:
            continue
        seen[path] = None
        if path.suffix.lower() == ".xml":
            stack.extend(_references(path, mjcf_files[0].resolve().parent))
    return sorted(seen)


def bundle_robot(path_or_name: str | os.PathLike[str]) -> RobotBundle:
    """Load a robot description and read it, with its MJCF files, into a bundle.

    Args:
        path_or_name: a TOML file or a name in ``configs/`` (as ``load_robot``).

    Raises:
        ConfigError: the description is invalid, or a file its MJCF names is missing.
    """
    from fpca_robot.robot import load_robot

    config = load_robot(os.fspath(path_or_name))
    if config.source is None:  # pragma: no cover - load_robot always reads a file
        raise ConfigError(f"robot {config.name}: no TOML file to send to the workers")
    mjcfs = [config.mjcf] + ([config.scene] if config.scene is not None else [])
    files = _collect(mjcfs)
    root = Path(os.path.commonpath([str(p.parent) for p in files]))
    rel = {p: p.relative_to(root).as_posix() for p in files}
    return RobotBundle(
        name=config.name, source=str(config.source), toml=config.source.read_bytes(),
        mjcf=rel[config.mjcf.resolve()],
        scene=rel[config.scene.resolve()] if config.scene is not None else None,
        files=tuple((rel[p], p.read_bytes()) for p in files))


_LOADED: dict[str, RobotConfig] = {}
_FOLDERS: list[str] = []


def _remove_folders() -> None:
    for folder in _FOLDERS:
        shutil.rmtree(folder, ignore_errors=True)


def load_bundle(bundle: RobotBundle) -> RobotConfig:
    """The bundle's robot, from files written once per process into a temporary folder.

    Raises:
        ConfigError: the TOML is invalid (named by the client's file name).
    """
    key = bundle.digest
    config = _LOADED.get(key)
    if config is not None:
        return config
    from fpca_robot.robot.config_toml import parse_robot_file

    if not _FOLDERS:
        atexit.register(_remove_folders)
    folder = Path(tempfile.mkdtemp(prefix=f"fpca-robot-{bundle.name}-"))
    _FOLDERS.append(str(folder))
    for rel, data in bundle.files:
        target = (folder / "files" / rel).resolve()
        if not target.is_relative_to(folder):
            raise ConfigError(f"robot {bundle.name}: file {rel!r} lies outside the bundle")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    toml_path = folder / Path(bundle.source).name
    toml_path.write_bytes(bundle.toml)
    try:
        loaded = parse_robot_file(toml_path, require_mjcf=False)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace(str(toml_path), bundle.source)) from None
    config = replace(loaded, mjcf=folder / "files" / bundle.mjcf,
                     scene=None if bundle.scene is None else folder / "files" / bundle.scene)
    _LOADED.clear()  # one robot per process
    _LOADED[key] = config
    return config
