"""Where a bag's data is: a directory or a single ``.mcap`` file, the same way for every command.

- A path that does not exist: "no such path".
- A file: a bag if it is an MCAP file (it starts with the MCAP magic), whatever its name.
- A directory with ``metadata.yaml``: the files its ``relative_file_paths`` list. Each must be
  a plain relative path that stays inside the directory (no absolute path, no ``..``, no
  symbolic link out of it): rosbag2 joins them to the directory, so a crafted list could
  otherwise make a tool read any file the user can.
- A directory without ``metadata.yaml``: every ``*.mcap`` in it, read from their summaries
  (a note says so).

The summaries themselves are opened by :mod:`dualarm_sim.recordings.container`; a file that
ends without one is the only case that names ``record --repair``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from dualarm_sim.recordings.errors import BadMetadata, NoSuchBag, NotABag
from dualarm_sim.recordings.metadata import read_metadata_yaml

#: The first bytes of every MCAP file.
MAGIC = b"\x89MCAP0\r\n"
#: The ``storage_identifier`` of the bags this reader opens.
STORAGE = "mcap"


@dataclass(frozen=True)
class BagFiles:
    """A bag located: the path as given, its directory, its MCAP files, its ``metadata.yaml``
    (checked; None when there is none or the bag is one file) and a note on where the facts
    come from (empty when from ``metadata.yaml``)."""

    path: Path
    directory: Path
    files: tuple[Path, ...]
    metadata_yaml: dict | None
    note: str = ""

    @property
    def single_file(self) -> bool:
        return self.path.is_file()


def is_mcap(path: Path) -> bool:
    """Whether the file ``path`` starts with the MCAP magic."""
    try:
        with open(path, "rb") as f:
            return f.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


def looks_like_bag(path) -> bool:
    """Whether ``path`` is meant as a bag: an MCAP file (by its magic or a ``.mcap`` name), or a
    directory with ``metadata.yaml`` or a ``.mcap`` file. :func:`locate` then says what is
    wrong with it, if anything."""
    path = Path(path)
    if path.is_file():
        return path.suffix == ".mcap" or is_mcap(path)
    return path.is_dir() and ((path / "metadata.yaml").exists() or any(path.glob("*.mcap")))


def _listed(bag_dir: Path, md: dict, meta: Path) -> list[Path]:
    root = bag_dir.resolve()
    files = []
    for name in md["relative_file_paths"]:
        p = PurePosixPath(name)
        if not name or p.is_absolute() or ".." in p.parts or "\\" in name or "\0" in name:
            raise BadMetadata(f"{meta}: relative_file_paths holds {name!r}, which is not a path inside the bag "
                              "(absolute or with '..'): refused")
        f = bag_dir / p
        if not f.resolve().is_relative_to(root):
            raise BadMetadata(f"{meta}: relative_file_paths holds {name!r}, which leads out of the bag "
                              f"(to {f.resolve()}): refused")
        files.append(f)
    return files


def locate(path) -> BagFiles:
    """The bag at ``path`` (a directory or one MCAP file); :class:`~.errors.BagError` if there is none.

    Raises
    ------
    NoSuchBag
        Nothing at ``path``.
    NotABag
        A file that is not MCAP, a directory without ``metadata.yaml`` or ``.mcap`` file, a
        listed file that is missing or not MCAP, a storage other than mcap.
    BadMetadata
        ``metadata.yaml`` is not rosbag2 metadata or lists a file outside the directory.
    """
    path = Path(path)
    if not path.exists():
        raise NoSuchBag(f"{path}: no such path")
    if path.is_file():
        if not is_mcap(path):
            raise NotABag(f"{path}: not an MCAP file (it does not start with the MCAP magic); a bag is a directory "
                          "with metadata.yaml and .mcap files, or one .mcap file")
        return BagFiles(path, path.parent, (path,), None)
    if not path.is_dir():
        raise NotABag(f"{path}: neither a directory nor a file")
    meta = path / "metadata.yaml"
    if not meta.exists():
        files = sorted(p for p in path.glob("*.mcap") if p.is_file())
        if not files:
            raise NotABag(f"{path} has no metadata.yaml and no .mcap file: not a bag")
        _check_mcap(path, files)
        return BagFiles(path, path, tuple(files), None, f"{path} has no metadata.yaml; read the MCAP summary instead")
    md = read_metadata_yaml(meta)
    if md["storage_identifier"] != STORAGE:
        raise NotABag(f"{meta}: storage {md['storage_identifier']!r}: only {STORAGE} bags are read")
    files = _listed(path, md, meta)
    if not files:
        raise NotABag(f"{meta} lists no file (relative_file_paths is empty): not a bag")
    for f in files:
        if not f.is_file():
            others = [p for p in path.glob("*.mcap") if p not in files]
            raise NotABag(f"{path}: {f.name}, listed in metadata.yaml, is missing"
                          + (f" (the directory holds {', '.join(p.name for p in others[:3])})" if others else ""))
    _check_mcap(path, files)
    return BagFiles(path, path, tuple(files), md)


def _check_mcap(bag_dir: Path, files) -> None:
    for f in files:
        if not is_mcap(f):
            raise NotABag(f"{f}: not an MCAP file (it does not start with the MCAP magic)")
