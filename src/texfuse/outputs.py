"""Output folders that never lose a file.

What is guaranteed (the README states the same):

- An output folder is built under a temporary name beside it
  (``.NAME.<random>.part``) and renamed into place only once complete.
- A new output folder's name is reserved at the start (an empty folder
  ``NAME``), so a second run into the same name fails at once instead of
  replacing the first one's result; the final rename succeeds only while
  that reservation is still empty, so files someone put there meanwhile are
  never removed (the finished result is then left under a name the error
  gives).
- ``overwrite`` replaces only a folder that texfuse wrote: one holding the
  stamp file ``.texfuse-output`` and no file that the stamp does not list,
  and never one that is, or holds, an input, the mesh or the config. The
  old folder is removed only after the new one is in place.
- Interrupted by Ctrl-C, SIGTERM or SIGHUP, a run removes its temporary
  folder and its reservation. Killed by SIGKILL, it cannot: the next run in
  the same parent folder removes the temporary folders (and empty
  reservations) of runs whose process is gone.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import tempfile
import time
from pathlib import Path

from .errors import TexfuseError

#: the file that marks a folder as texfuse's output (and lists the files it wrote)
STAMP = ".texfuse-output"
#: the file in a temporary folder that names the process building it
OWNER = ".texfuse-owner"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _process_start(pid: int) -> str | None:
    """The start time of process ``pid`` (field 22 of /proc/PID/stat), None when it does not run.

    A process that has exited but is not yet reaped by its parent (a zombie,
    state Z or X) does not run: a worker a process pool lost is one until
    the pool collects it, and its leftovers are to be removed.
    """
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read().decode("ascii", "replace")
        fields = stat.rsplit(")", 1)[1].split()
        return None if fields[0] in ("Z", "X") else fields[19]
    except (OSError, IndexError):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return None
        except PermissionError:
            return "?"
        return "?"


def _alive(owner: dict) -> bool:
    pid = owner.get("pid")
    if not isinstance(pid, int) or owner.get("host", socket.gethostname()) != socket.gethostname():
        return True  # not ours to judge: no pid, or a process on another machine sharing this folder
    start = _process_start(pid)
    return start is not None and (start == "?" or owner.get("start") in (None, "?", start))


def same_path(a, b) -> bool:
    """True when two paths name the same file: by resolved path, or ``os.path.samefile`` when both exist."""
    a, b = Path(a), Path(b)
    try:
        if a.exists() and b.exists() and os.path.samefile(a, b):
            return True
    except OSError:
        pass
    return a.resolve() == b.resolve()


def refuse_overwriting_inputs(output, inputs, what="output") -> None:
    """Refuse an output file that is one of the inputs (same path, or the same file by ``samefile``)."""
    for p in inputs:
        if p is not None and same_path(output, p):
            raise TexfuseError(f"{what} '{output}' is one of the inputs ('{p}'); choose another name")


def referenced_files(mesh_path) -> list[Path]:
    """The files a mesh file reads besides itself: an OBJ's MTL files and their maps, a glTF's buffers and images.

    These are inputs too: an output must not replace them.
    """
    mesh_path = Path(mesh_path)
    out = []
    suffix = mesh_path.suffix.lower()
    try:
        if suffix == ".obj":
            for mtl in _statements(mesh_path, ("mtllib",)):
                mtl_path = mesh_path.parent / mtl
                out.append(mtl_path)
                out += [mtl_path.parent / m for m in _statements(mtl_path, (
                    "map_kd", "map_ka", "map_ks", "map_d", "map_bump", "bump", "norm", "disp", "map_ns"))]
        elif suffix == ".gltf":
            data = json.loads(mesh_path.read_text(encoding="utf-8"))
            for item in [*data.get("buffers", []), *data.get("images", [])]:
                uri = item.get("uri") if isinstance(item, dict) else None
                if isinstance(uri, str) and not uri.startswith("data:"):
                    from urllib.parse import unquote

                    out.append(mesh_path.parent / unquote(uri))
    except (OSError, ValueError, AttributeError):
        pass  # an unreadable file is the loader's to report
    return out


def _statements(path: Path, keywords) -> list[str]:
    """The arguments of the lines of an OBJ or MTL file that start with one of ``keywords`` (last token)."""
    found = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            parts = line.strip().split()
            if len(parts) >= 2 and parts[0].lower() in keywords:
                found.append(parts[-1] if parts[0].lower() != "mtllib" else " ".join(parts[1:]))
    return found


def _inside(path: Path, folder: Path) -> bool:
    try:
        Path(path).resolve().relative_to(Path(folder).resolve())
        return True
    except ValueError:
        return False


def _stamped_files(folder: Path) -> set | None:
    """The file names a texfuse stamp in ``folder`` lists, or None when it has no readable stamp."""
    try:
        data = json.loads((folder / STAMP).read_text(encoding="utf-8"))
        return set(data["files"]) | {STAMP}
    except (OSError, ValueError, KeyError, TypeError):
        return None


def check_output_folder(output, overwrite: bool = False, protect=()) -> Path:
    """Check, before any work, that ``output`` may be written (and replaced with ``overwrite``).

    Refused: a file; a symbolic link; a missing or unwritable parent; an existing folder
    without ``overwrite``; with ``overwrite``, a folder texfuse did not write
    (no stamp, or files the stamp does not list), the current folder or one
    above it, a folder that holds one of ``protect`` (inputs, mesh, config),
    or one whose entries cannot be removed.
    """
    output = Path(output)
    if output.name in ("", ".", ".."):
        raise TexfuseError(f"output folder '{output}' must name a folder, not '.' or '..'")
    if output.is_symlink():  # renaming would move the link, not its folder: give the folder itself
        raise TexfuseError(f"output folder '{output}' is a symbolic link (to '{os.readlink(output)}'); "
                           "give the folder it points to, or another name")
    if output.exists() and not output.is_dir():
        raise TexfuseError(f"output folder '{output}' is a file")
    parent = output.parent if str(output.parent) else Path(".")
    if not parent.is_dir():
        raise TexfuseError(f"output folder '{output}': its parent '{parent}' does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise TexfuseError(f"output folder '{output}': its parent '{parent}' is not writable")
    if len(os.fsencode(output.name)) > 200:
        raise TexfuseError(f"output folder '{output.name[:40]}...': the name is too long (at most 200 bytes)")
    for p in protect:
        if p is not None and _inside(p, output):
            raise TexfuseError(f"output folder '{output}' holds '{p}', an input of this run; choose another folder")
    if output.exists():
        if not overwrite:
            raise TexfuseError(f"output folder '{output}' exists (use overwrite=True / --overwrite to replace it)")
        if _inside(Path.cwd(), output):
            raise TexfuseError(f"output folder '{output}' is the current folder or holds it; it cannot be replaced")
        listed = _stamped_files(output)
        if listed is None:
            if not any(output.iterdir()):
                return output  # an empty folder: nothing to lose
            raise TexfuseError(f"output folder '{output}' was not written by texfuse (it has no {STAMP} stamp); "
                               "--overwrite replaces only texfuse's own output folders")
        extra = sorted(p.name for p in output.iterdir() if p.name not in listed or p.is_dir())
        if extra:
            shown = ", ".join(extra[:3]) + (" ..." if len(extra) > 3 else "")
            raise TexfuseError(f"output folder '{output}' holds files texfuse did not write ({shown}); "
                               "move them away or choose another folder")
        if not os.access(output, os.W_OK | os.X_OK):
            raise TexfuseError(f"output folder '{output}' cannot be replaced: its entries cannot be removed "
                               "(no write permission)")
    return output


def remove_leftovers(parent: Path) -> list[Path]:
    """Remove the temporary folders (and empty reservations) of texfuse runs in ``parent`` that are gone.

    Only folders holding texfuse's owner file whose process no longer runs
    are removed. Returns what was removed.
    """
    removed = []
    try:
        entries = list(Path(parent).iterdir())
    except OSError:
        return removed
    for tmp in entries:
        if not (tmp.name.startswith(".") and tmp.name.endswith(".part") and tmp.is_dir()):
            continue
        try:
            owner = json.loads((tmp / OWNER).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if not isinstance(owner, dict) or _alive(owner):
            continue
        shutil.rmtree(tmp, ignore_errors=True)
        removed.append(tmp)
        reserved = owner.get("reserved")
        if reserved:
            with contextlib.suppress(OSError):
                (Path(parent) / reserved).rmdir()  # only when still empty
    return removed


def _write_owner(tmp: Path, reserved: str | None) -> None:
    pid = os.getpid()
    info = {"pid": pid, "start": _process_start(pid), "host": socket.gethostname(), "reserved": reserved,
            "time": time.time()}
    (tmp / OWNER).write_text(json.dumps(info), encoding="utf-8")


def write_stamp(folder: Path) -> None:
    """Mark ``folder`` as texfuse's output, listing the files in it."""
    from . import __version__

    files = sorted(p.name for p in folder.iterdir() if p.name not in (STAMP, OWNER))
    (folder / STAMP).write_text(json.dumps({"texfuse": __version__, "files": files}, indent=1) + "\n",
                                encoding="utf-8")


@contextlib.contextmanager
def staged_folder(output, overwrite: bool = False):
    """Yield a temporary folder beside ``output``; on success it becomes ``output``, else it is removed.

    See the module docstring for what is guaranteed. Call
    :func:`check_output_folder` first.
    """
    output = Path(output)
    parent = output.parent if str(output.parent) else Path(".")
    remove_leftovers(parent)
    reserved = None
    if not output.exists():
        try:
            output.mkdir()  # reserve the name: a second run into it fails here
        except FileExistsError:
            raise TexfuseError(f"output folder '{output}' appeared meanwhile (another run?); "
                               "choose another folder") from None
        reserved = output.name
    elif not overwrite:
        raise TexfuseError(f"output folder '{output}' exists (use overwrite=True / --overwrite to replace it)")
    tmp = Path(tempfile.mkdtemp(prefix=f".{output.name}.", suffix=".part", dir=parent))
    done = False
    try:
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700; give the folder the usual mode
        _write_owner(tmp, reserved)
        try:
            yield tmp
        except OSError as exc:  # name the file where it was to go, not its staged path
            _name_final(exc, tmp, output)
            raise
        write_stamp(tmp)
        with _signals_held():  # the renames below run whole: no old folder is left half moved
            (tmp / OWNER).unlink()
            _finish(tmp, output, reserved is not None)
            done = True
    finally:
        if not done:
            if reserved:  # first the reservation, so a kill now leaves the owned temporary folder to clean up
                with contextlib.suppress(OSError):
                    output.rmdir()  # only when still empty
            shutil.rmtree(tmp, ignore_errors=True)


def _name_final(exc: OSError, tmp: Path, output: Path) -> None:
    """Point ``exc``'s file names inside the staged folder ``tmp`` at the same names in ``output``."""
    for attr in ("filename", "filename2"):
        name = getattr(exc, attr, None)
        if isinstance(name, str) and (name == str(tmp) or name.startswith(str(tmp) + os.sep)):
            setattr(exc, attr, str(output) + name[len(str(tmp)):])


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT, SIGTERM and SIGHUP (delivered when the block ends) in the main thread."""
    held = {signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", signal.SIGTERM)}
    import threading

    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _finish(tmp: Path, output: Path, reserved: bool) -> None:
    """Move the finished folder ``tmp`` onto ``output``, never losing what is there.

    ``reserved``: the run made ``output`` as an empty reservation (it did not exist before).
    """
    def keep_result(reason):
        kept = output.with_name(f"{output.name}.texfuse-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}")
        os.replace(tmp, kept)
        raise TexfuseError(f"output folder '{output}' {reason}; the finished result was left in '{kept}'")

    if reserved or not output.is_dir() or not any(output.iterdir()):
        try:
            os.replace(tmp, output)  # onto the still-empty reservation, or a name that is free again
        except OSError:
            keep_result("was filled by someone else during the run")
        return
    listed = _stamped_files(output)
    if listed is None:
        keep_result("changed during the run (it is no longer a texfuse output folder)")
    old = Path(tempfile.mkdtemp(prefix=f".{output.name}.", suffix=".old", dir=output.parent))
    moved = old / output.name
    os.replace(output, moved)
    os.replace(tmp, output)
    extra = [p.name for p in moved.iterdir() if p.name not in listed or p.is_dir()]
    if extra:  # someone added files while we ran: keep the old folder rather than delete them
        kept = output.with_name(f"{output.name}.replaced-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}")
        os.replace(moved, kept)
        os.rmdir(old)
        raise TexfuseError(f"output folder '{output}' was replaced, but files added to the old one during the run "
                           f"({', '.join(sorted(extra)[:3])}) were kept in '{kept}'")
    shutil.rmtree(old, ignore_errors=True)
