"""Multilayer EXR read/write as Blender writes it, through OpenImageIO.

Blender's two layouts (both checked against real renders, see tests/test_exr.py):

- 4.x single-part: one header, every channel named ``<layer>.<pass>.<chan>``; multiview files
  list their views in the ``multiView`` attribute and name channels
  ``<layer>.<pass>.<view>.<chan>``.
- 5.x multi-part: one part (OIIO subimage) per pass named ``<layer>.<pass>`` (``-<view>``
  appended for multiview), with a ``view`` attribute; channel names carry no view.

``read_exr`` turns either into an ``ExrImage``: every channel as an H x W float32 array, rows
top-down (OpenImageIO order), grouped by (layer, view). ``write_exr`` writes it back in the same
layout with the added passes, atomically (temporary file in the same folder + ``os.replace``) and
never over the file it was read from. The VAO++ camera is stored as JSON in the header attribute
``vaopp/camera`` (``vaopp/camera/<view>`` per view) next to the standard OpenEXR
``worldToCamera`` matrix.

OpenImageIO is imported inside the functions: the add-on imports this module inside Blender, where
the core must work without it.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .core.camera import Camera, CameraError

CAMERA_ATTR = "vaopp/camera"
AO_PASS = "VAO"  # <layer>.VAO.V: the AO factor, 1 = unoccluded
AO_COMBINED_PASS = "VAOCombined"  # <layer>.VAOCombined.RGBA: Combined with VAO++ applied

# Attributes OpenImageIO or OpenEXR compute themselves: copying them would be wrong or ignored.
_SKIP_ATTRS = ("oiio:", "openexr:chunkCount", "name", "view", "multiView", "worldToCamera",
               "worldtocamera", CAMERA_ATTR)


class ExrError(ValueError):
    """An EXR cannot be read or written; the message names the file and the problem."""


@dataclass
class ExrChannel:
    """One channel of the file. ``name`` is the full channel name as stored."""

    name: str
    layer: str  # view layer ("" for channels outside any layer, e.g. plain R/G/B)
    pass_name: str
    chan: str  # the last component: R, G, B, A, X, Y, Z, V ...
    view: str | None  # None for single-view files
    data: np.ndarray  # H x W float32, row 0 at the top
    part: int  # subimage index (0 for single-part files)
    fmt: str = "float"  # pixel type in the file ("half", "float", "uint")


@dataclass
class ExrLayer:
    """The passes of one view layer in one view: ``passes[pass_name][chan]`` = H x W float32."""

    name: str
    view: str | None
    passes: dict[str, dict[str, np.ndarray]]
    path: str = ""

    @property
    def label(self) -> str:
        return self.name if self.view is None else f"{self.name} (view {self.view})"

    def _channels(self, pass_name: str, chans: str, optional: str = "") -> np.ndarray | None:
        p = self.passes.get(pass_name)
        if p is None:
            return None
        missing = [c for c in chans if c not in p and c not in optional]
        if missing:
            raise ExrError(f"{self.path}: layer {self.label}: pass {pass_name} has channels "
                           f"{', '.join(sorted(p))}, expected {', '.join(chans)}")
        return np.stack([p[c] if c in p else np.ones_like(p[chans[0]]) for c in chans], axis=-1)

    def depth(self) -> np.ndarray | None:
        """``<layer>.Depth.Z`` (H x W) or None when the layer has no Depth pass."""
        d = self._channels("Depth", "Z")
        return None if d is None else d[..., 0]

    def normal(self) -> np.ndarray | None:
        """``<layer>.Normal.XYZ`` (H x W x 3, world space) or None."""
        return self._channels("Normal", "XYZ")

    def combined(self) -> np.ndarray | None:
        """``<layer>.Combined.RGBA`` (H x W x 4; alpha 1 when the file has none) or None."""
        return self._channels("Combined", "RGBA", optional="A")


@dataclass
class ExrImage:
    """A whole multilayer EXR in memory. Build with ``read_exr``; change with ``set_pass`` and
    ``set_camera``; write with ``write_exr``."""

    path: str
    width: int
    height: int
    multipart: bool
    views: tuple[str, ...]  # () for single-view files
    channels: list[ExrChannel]
    part_attrs: list[dict[str, Any]] = field(default_factory=list)  # per part, copied on write
    cameras: dict[str | None, Camera] = field(default_factory=dict)  # None = file-wide camera

    # --- reading ------------------------------------------------------------------------------
    def layers(self) -> list[ExrLayer]:
        """Every (layer, view) in file order."""
        out: dict[tuple[str, str | None], ExrLayer] = {}
        for c in self.channels:
            key = (c.layer, c.view)
            if key not in out:
                out[key] = ExrLayer(c.layer, c.view, {}, self.path)
            out[key].passes.setdefault(c.pass_name, {})[c.chan] = c.data
        return list(out.values())

    def layer_names(self) -> list[str]:
        return list(dict.fromkeys(c.layer for c in self.channels))

    def depth_layers(self, name: str | None = None) -> list[ExrLayer]:
        """The (layer, view)s that have a Depth pass, optionally only layer ``name``.

        Raises ExrError when there are none (naming the layers the file does have)."""
        if name is not None and name not in self.layer_names():
            raise ExrError(f"{self.path}: no view layer {name!r} (the file has "
                           f"{_names(self.layer_names())})")
        found = [ly for ly in self.layers() if (name is None or ly.name == name)
                 and "Depth" in ly.passes]
        if not found:
            where = f"layer {name!r}" if name is not None else "any layer"
            raise ExrError(f"{self.path}: no Depth pass in {where} (enable the Z pass in "
                           "View Layer properties > Passes)")
        return found

    def camera(self, view: str | None = None) -> Camera | None:
        """The stored VAO++ camera for ``view`` (falls back to the file-wide one), or None."""
        return self.cameras.get(view) or self.cameras.get(None)

    # --- changing -----------------------------------------------------------------------------
    def set_pass(self, layer: str, pass_name: str, chans: dict[str, np.ndarray],
                 view: str | None = None) -> None:
        """Add or replace ``<layer>.<pass_name>.<chan>`` for every chan (H x W arrays)."""
        if view is not None and view not in self.views:
            raise ExrError(f"{self.path}: no view {view!r} (views: {_names(self.views)})")
        if view is None and self.views:
            raise ExrError(f"{self.path}: multiview file: name the view ({_names(self.views)})")
        arrays = {}
        for chan, a in chans.items():
            a = np.asarray(a, dtype=np.float32)
            if a.shape != (self.height, self.width):
                raise ExrError(f"{self.path}: {layer}.{pass_name}.{chan} has shape {a.shape}, "
                               f"expected ({self.height}, {self.width})")
            arrays[chan] = a
        self.channels = [c for c in self.channels if not (
            c.layer == layer and c.pass_name == pass_name and c.view == view)]
        if self.multipart:
            part = max((c.part for c in self.channels), default=-1) + 1
        else:
            part = 0
        for chan, a in arrays.items():
            parts = [layer, pass_name] + ([view] if view is not None and not self.multipart
                                          else []) + [chan]
            name = ".".join(p for p in parts if p)
            self.channels.append(ExrChannel(name, layer, pass_name, chan, view, a, part))

    def set_camera(self, camera: Camera, view: str | None = None) -> None:
        self.cameras[view] = camera


def _names(items) -> str:
    items = list(items)
    return ", ".join(repr(i) for i in items) if items else "none"


def _oiio():
    try:
        import OpenImageIO as oiio
    except ImportError as exc:
        raise ExrError("OpenImageIO is not installed (pip install OpenImageIO; "
                       "tools/setup.sh does this)") from exc
    return oiio


def _split_channel(name: str, views: tuple[str, ...]) -> tuple[str, str, str, str | None]:
    """``layer.pass[.view].chan`` -> (layer, pass, chan, view). Layer names may contain dots,
    so the name is split from the right, as Blender's own reader does."""
    parts = name.split(".")
    chan = parts[-1]
    view = None
    if views and len(parts) >= 3 and parts[-2] in views:
        view = parts[-2]
        parts = parts[:-2] + [chan]
    elif views:
        view = views[0]  # OpenEXR multiView: channels without a view belong to the default view
    if len(parts) == 1:
        return "", "", chan, view
    return ".".join(parts[:-2]), parts[-2], chan, view


def _camera_from_json(path: str, attr: str, text: Any) -> Camera:
    try:
        return Camera.from_dict(json.loads(str(text)))
    except json.JSONDecodeError as exc:
        raise ExrError(f"{path}: header attribute {attr} is not valid JSON: {exc.msg}") from exc
    except (CameraError, TypeError) as exc:
        raise ExrError(f"{path}: header attribute {attr}: {exc}") from exc


def read_exr(path: str | os.PathLike) -> ExrImage:
    """Read a (multilayer, single- or multi-part) EXR. Raises ExrError naming file and problem."""
    oiio = _oiio()
    path = str(path)
    if not os.path.isfile(path):
        raise ExrError(f"{path}: no such file" if not os.path.exists(path)
                       else f"{path}: not a regular file")
    inp = oiio.ImageInput.open(path)
    if inp is None:
        msg = oiio.geterror().strip().splitlines()
        raise ExrError(f"{path}: cannot read ({msg[0] if msg else 'unknown error'})")
    try:
        if inp.format_name() != "openexr":
            raise ExrError(f"{path}: not an OpenEXR file (it is {inp.format_name()})")
        specs = []
        while inp.seek_subimage(len(specs), 0):
            specs.append(inp.spec().copy())
        if not specs:
            raise ExrError(f"{path}: the file holds no image")
        s0 = specs[0]
        width, height = s0.width, s0.height
        views: list[str] = list(s0.getattribute("multiView") or ())
        for i, s in enumerate(specs):
            if s.deep:
                raise ExrError(f"{path}: part {i} is a deep image (not supported)")
            if (s.width, s.height) != (width, height):
                raise ExrError(f"{path}: part {i} is {s.width}x{s.height}, part 0 is "
                               f"{width}x{height}")
            if (s.x, s.y, s.width, s.height) != (s.full_x, s.full_y, s.full_width,
                                                 s.full_height):
                raise ExrError(f"{path}: data window differs from the display window "
                               "(cropped border render); render without 'Crop to Render "
                               "Region'")
            v = s.getattribute("view")
            if v and v not in views:
                views.append(str(v))
        views_t = tuple(views)
        channels: list[ExrChannel] = []
        part_attrs: list[dict[str, Any]] = []
        cameras: dict[str | None, Camera] = {}
        for i, s in enumerate(specs):
            pixels = inp.read_image(i, 0, 0, s.nchannels, "float")
            err = inp.geterror()
            if pixels is None or err:
                first = err.strip().splitlines()[0] if err.strip() else "read failed"
                raise ExrError(f"{path}: corrupt or truncated (part {i}: {first})")
            pixels = np.asarray(pixels, dtype=np.float32).reshape(height, width, s.nchannels)
            part_view = s.getattribute("view")
            fmts = [str(f) for f in s.channelformats] or [str(s.format)] * s.nchannels
            for k, cname in enumerate(s.channelnames):
                layer, pass_name, chan, view = _split_channel(cname, () if part_view else views_t)
                if part_view:
                    view = str(part_view)
                channels.append(ExrChannel(cname, layer, pass_name, chan, view,
                                           np.ascontiguousarray(pixels[..., k]), i, fmts[k]))
            attrs = {}
            for a in s.extra_attribs:
                if a.name.startswith(CAMERA_ATTR):
                    key = a.name[len(CAMERA_ATTR) + 1:] or None
                    cameras[key] = _camera_from_json(path, a.name, a.value)
                elif not any(a.name == p or (p.endswith(":") and a.name.startswith(p))
                             for p in _SKIP_ATTRS):
                    attrs[a.name] = (a.type, a.value)
            if s.getattribute("name"):
                attrs["name"] = (oiio.TypeString, str(s.getattribute("name")))
            part_attrs.append(attrs)
    finally:
        inp.close()
    return ExrImage(path, width, height, len(specs) > 1, views_t, channels, part_attrs, cameras)


def read_camera(path: str | os.PathLike, view: str | None = None) -> Camera | None:
    """The VAO++ camera stored in an EXR header (``vaopp/camera[/<view>]``), or None."""
    oiio = _oiio()
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ExrError(f"{path}: cannot read ({oiio.geterror().strip() or 'unknown error'})")
    try:
        spec = inp.spec()
        for name in ([f"{CAMERA_ATTR}/{view}"] if view else []) + [CAMERA_ATTR]:
            text = spec.getattribute(name)
            if text is not None:
                return _camera_from_json(str(path), name, text)
        return None
    finally:
        inp.close()


def read_world_to_camera(path: str | os.PathLike, part: int = 0) -> np.ndarray | None:
    """The standard ``worldToCamera`` header matrix (4 x 4, OpenEXR row-vector convention), or
    None."""
    oiio = _oiio()
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ExrError(f"{path}: cannot read ({oiio.geterror().strip() or 'unknown error'})")
    try:
        if not inp.seek_subimage(part, 0):
            raise ExrError(f"{path}: no part {part}")
        m = inp.spec().getattribute("worldToCamera")
        return None if m is None else np.asarray(m, dtype=np.float32).reshape(4, 4)
    finally:
        inp.close()


def world_to_camera(camera: Camera) -> np.ndarray:
    """OpenEXR's ``worldToCamera`` for a Blender camera: Imath multiplies row vectors
    (p' = p M), so it is the transpose of the inverse of Blender's column-vector matrix_world.
    Camera space is Blender's (-z forward), as OpenEXR's convention."""
    m = np.asarray(camera.matrix_world, dtype=np.float64)
    return np.linalg.inv(m).T.astype(np.float32)


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """True when a and b name the same file (resolved paths, or hard links to one inode)."""
    if Path(a).resolve() == Path(b).resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_output_path(output: str | os.PathLike, input_path: str | os.PathLike | None) -> None:
    """Fail early (before any long computation) on an output that would replace the input or
    cannot be written. Raises ExrError."""
    output = str(output)
    if input_path is not None and same_file(output, input_path):
        raise ExrError(f"{output}: output is the input file; choose another output path")
    if not output.lower().endswith(".exr"):
        raise ExrError(f"{output}: output must end in .exr")
    folder = os.path.dirname(os.path.abspath(output))
    if not os.path.isdir(folder):
        raise ExrError(f"{output}: output folder {folder} does not exist")
    if os.path.isdir(output):
        raise ExrError(f"{output}: is a folder, not a file")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ExrError(f"{output}: output folder {folder} is not writable")


def write_exr(image: ExrImage, path: str | os.PathLike, *, allow_overwrite_input: bool = False,
              compression: str | None = None) -> None:
    """Write ``image`` to ``path`` in its own layout (single- or multi-part), with every channel
    and the stored cameras. Atomic: a temporary file in the same folder replaces ``path`` only
    once it is complete, so a failure leaves no partial file. Refuses to replace
    ``image.path`` unless ``allow_overwrite_input`` (the add-on rewriting its own render)."""
    oiio = _oiio()
    path = str(path)
    check_output_path(path, None if allow_overwrite_input else image.path)
    by_part: dict[int, list[ExrChannel]] = {}
    for c in image.channels:
        by_part.setdefault(c.part if image.multipart else 0, []).append(c)
    if not by_part:
        raise ExrError(f"{path}: nothing to write (no channels)")
    part_ids = sorted(by_part)
    specs, pixels = [], []
    for n, pid in enumerate(part_ids):
        chans = by_part[pid]
        fmts = [c.fmt if c.fmt in ("half", "float", "uint") else "float" for c in chans]
        spec = oiio.ImageSpec(image.width, image.height, len(chans),
                              fmts[0] if len(set(fmts)) == 1 else "float")
        spec.channelnames = tuple(c.name for c in chans)
        if len(set(fmts)) > 1:
            spec.channelformats = tuple(oiio.TypeDesc(f) for f in fmts)
        attrs = image.part_attrs[pid] if pid < len(image.part_attrs) else {}
        for name, (typ, value) in attrs.items():
            spec.attribute(name, typ, value)
        view = chans[0].view
        if image.multipart:
            if "name" not in attrs:
                base = f"{chans[0].layer}.{chans[0].pass_name}".strip(".")
                spec.attribute("name", base + (f"-{view}" if view else ""))
            if view:
                spec.attribute("view", view)
        elif image.views:
            spec.attribute("multiView", oiio.TypeDesc(f"string[{len(image.views)}]"),
                           image.views)
        if compression:
            spec.attribute("compression", compression)
        if n == 0:
            for key, cam in image.cameras.items():
                name = CAMERA_ATTR if key is None else f"{CAMERA_ATTR}/{key}"
                spec.attribute(name, json.dumps(cam.to_dict(), sort_keys=True))
        cam = image.camera(view)
        if cam is not None:
            spec.attribute("worldToCamera", oiio.TypeMatrix,
                           tuple(float(x) for x in world_to_camera(cam).ravel()))
        specs.append(spec)
        pixels.append(np.ascontiguousarray(np.stack([c.data for c in chans], axis=-1),
                                           dtype=np.float32))
    folder = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp.exr",
                                   dir=folder)
    except OSError as exc:
        raise ExrError(f"{path}: cannot write to {folder}: {exc.strerror}") from exc
    os.close(fd)
    try:
        out = oiio.ImageOutput.create("openexr")
        if out is None:
            raise ExrError(f"{path}: OpenImageIO has no OpenEXR writer")
        ok = out.open(tmp, tuple(specs)) if len(specs) > 1 else out.open(tmp, specs[0])
        for n, px in enumerate(pixels):
            if ok and n > 0:
                ok = out.open(tmp, specs[n], "AppendSubimage")
            ok = ok and out.write_image(px)
            if not ok:
                raise ExrError(f"{path}: write failed ({out.geterror().strip() or 'unknown'})")
        if not out.close():
            raise ExrError(f"{path}: write failed ({out.geterror().strip() or 'unknown'})")
        # mkstemp makes the file 0600; give the output the mode a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as exc:
        raise ExrError(f"{path}: cannot write: {exc.strerror or exc}") from exc
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
