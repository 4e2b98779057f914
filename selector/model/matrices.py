"""The matrix model file (``.npz`` numpy, ``.mat`` MATLAB) of an engine.

A ``.npz`` (numpy, no pickles) or ``.mat`` (MATLAB, via :func:`scipy.io.savemat`) file with

==================  =========================  ===============================================
key                 shape / type               meaning
==================  =========================  ===============================================
``D``, ``B``        (N, N) float               coefficients of ``x'`` and ``x``
``C``               (N, L) float               column ``l`` multiplies ``x_j(l)(t - tau_l)``
``E``               (N, K) float               input matrix, ``M(s) X = E U``
``variables``       N strings                  unknowns (state order)
``inputs``          K strings                  inputs
``link_variables``  L strings                  delayed variable of each link
``link_delays``     L strings                  delay name of each link
``delay_names``     M strings                  named delays ...
``taus``            M float                    ... and their values in seconds
``equations``       N strings, optional        equation names (default ``eq1 ... eqN``)
``channel_names``,  strings, optional          channel ``name: output / input``
``channel_outputs``,
``channel_inputs``
``gas_path_names``  strings, optional          gas paths and their delays, comma-separated
``gas_path_delays``
``name``            string, optional           model name (default: file stem)
``description``     string, optional
``selection``       JSON string, optional      the ``selection:`` defaults
==================  =========================  ===============================================

Strings may be given as char matrices or cell arrays in ``.mat`` files.  Models exported from
other tools need only ``D B C E``, the names and the link/delay arrays.  A file with the
arrays of MATLAB's and ControlSystems.jl's delay models (``A B1 B2 C1 C2 D11 D12 D21 D22
tau``, the LFT form) is read through :mod:`selector.model.lft`.
"""

from __future__ import annotations

import io
import json
import math
import struct
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ModelError, SettingError, control_character, printable, show_value
from ..files import atomic_output
from ..spec import check_settings
from .checks import check_channels, check_coefficients, check_regular
from .engine import Channel, Engine, Link
from .lft import is_lft, lft_matrices

__all__ = ["load_matrices", "save_matrices", "decode_strings"]


_STRING_KEYS = ("variables", "inputs", "equations", "link_variables", "link_delays",
                "delay_names", "channel_names", "channel_outputs", "channel_inputs",
                "gas_path_names", "gas_path_delays")


def save_matrices(engine: Engine, path: str | Path) -> Path:
    """Write ``engine`` as a ``.npz`` or ``.mat`` matrix model (format: module docstring)."""
    path = Path(path)
    chans = list(engine.channels.values())
    data: dict[str, Any] = {
        "D": engine.D, "B": engine.B, "C": engine.C, "E": engine.E,
        "variables": list(engine.variables), "inputs": list(engine.inputs),
        "equations": list(engine.equations),
        "link_variables": [l.variable for l in engine.links],
        "link_delays": [l.delay for l in engine.links],
        "delay_names": list(engine.delays), "taus": np.array(list(engine.delays.values()), float),
        "channel_names": [c.name for c in chans], "channel_outputs": [c.output for c in chans],
        "channel_inputs": [c.input for c in chans],
        "gas_path_names": list(engine.gas_paths),
        "gas_path_delays": [",".join(v) for v in engine.gas_paths.values()],
        "name": engine.name, "description": engine.description,
        "selection": json.dumps(dict(engine.defaults)),
    }
    suffix = path.suffix.lower()
    if suffix == ".npz":
        arrays = {k: (np.array(v, dtype=str) if k in _STRING_KEYS or isinstance(v, str) else v)
                  for k, v in data.items()}
        with atomic_output(path, "wb") as fh:      # np.savez would append .npz to other names
            np.savez(fh, **arrays)
    elif suffix == ".mat":
        from scipy.io import savemat
        cells = {}
        for k, v in data.items():
            if k in _STRING_KEYS:
                cell = np.empty((len(v), 1), dtype=object)
                for i, s in enumerate(v):
                    cell[i, 0] = s
                cells[k] = cell
            else:
                cells[k] = v
        with atomic_output(path, "wb") as fh:
            savemat(fh, cells, do_compression=True)
    else:
        raise ModelError(f"unknown matrix file type '{path.suffix}' (use .npz or .mat)",
                         file=str(path))
    return path


def decode_strings(value) -> list[str]:
    """Strings from a numpy str array, a MATLAB char matrix or a cell array."""
    a = np.asarray(value)
    if a.dtype == object:
        return [s for item in a.ravel() for s in decode_strings(item)] if a.size else []
    if a.dtype.kind in "US":                      # loadmat gives one string per char-matrix row
        return [(x.decode() if isinstance(x, bytes) else str(x)).strip() for x in a.ravel()]
    if a.size == 0:
        return []
    raise TypeError(f"not strings: {a.dtype}")


#: Most bytes one array other than ``D B C E`` may declare (names, delays, text): the
#: headers are read first, so a compressed member that would inflate past it is never read.
MAX_ARRAY_BYTES = 64 * 2 ** 20

#: MATLAB v5 array classes: (numpy kind, bytes per element).
_MAT_CLASSES = {1: ("O", 8), 2: ("O", 8), 3: ("O", 8), 4: ("U", 2), 5: ("f", 8), 6: ("f", 8),
                7: ("f", 4), 8: ("i", 1), 9: ("u", 1), 10: ("i", 2), 11: ("u", 2),
                12: ("i", 4), 13: ("u", 4), 14: ("i", 8), 15: ("u", 8)}


def _inflated_size(body: bytes, cap: int) -> int:
    """Bytes a zlib stream inflates to, counted in 1 MiB pieces and discarded (at most
    ``cap + 1``: a bomb is never inflated past the cap)."""
    d, total, view = zlib.decompressobj(), 0, memoryview(body)
    for a in range(0, len(body), 1 << 16):
        chunk = d.decompress(view[a:a + (1 << 16)], cap + 1 - total)
        total += len(chunk)
        while d.unconsumed_tail and total <= cap:
            chunk = d.decompress(d.unconsumed_tail, cap + 1 - total)
            total += len(chunk)
        if total > cap:
            return cap + 1
    return total


def _mat_headers(data: bytes) -> tuple[dict, dict]:
    """``{name: (shape, kind, bytes)}`` of the variables of a MATLAB v5 file, from the first
    bytes of each element (a compressed one is inflated only as far as its header: 4 KiB),
    and ``{name: (start, end)}``, each variable's element in ``data``."""
    if len(data) < 128 or not data[:10].startswith(b"MATLAB 5.0"):
        raise ValueError("not a MATLAB 5.0 MAT-file (v4 and v7.3/HDF5 files are not read)")
    e = "<" if data[126:128] == b"IM" else ">"
    out, where, pos = {}, {}, 128

    def tag(buf, at):
        mtype, size = struct.unpack_from(e + "II", buf, at)
        if mtype >> 16:                               # small data element: 4 bytes inline
            return mtype & 0xFFFF, mtype >> 16, at + 4, at + 8
        return mtype, size, at + 8, at + 8 + size + (-size % 8)

    while pos + 8 <= len(data):
        mtype, size = struct.unpack_from(e + "II", data, pos)
        body = data[pos + 8:pos + 8 + size]
        first = pos
        pos += 8 + size + (0 if mtype == 15 else -size % 8)
        inner = zlib.decompressobj().decompress(body, 4096) if mtype == 15 else \
            data[pos - 8 - size - (-size % 8):pos]
        if len(inner) < 8 or struct.unpack_from(e + "I", inner, 0)[0] != 14:   # miMATRIX
            continue
        _, _, start, nxt = tag(inner, 8)                          # array flags
        cls = struct.unpack_from(e + "I", inner, start)[0] & 0xFF
        complex_ = bool(struct.unpack_from(e + "I", inner, start)[0] & 0x800)
        _, dsize, start, nxt = tag(inner, nxt)                    # dimensions (int32)
        shape = struct.unpack_from(e + f"{dsize // 4}i", inner, start)
        _, nsize, start, _ = tag(inner, nxt)                      # name
        name = inner[start:start + nsize].decode("latin-1")
        kind, item = _MAT_CLASSES.get(cls, ("O", 8))
        nbytes = math.prod(shape) * item * (2 if complex_ else 1)
        if mtype == 15 and kind in "OU":    # cells, text: what they hold is not in the header
            nbytes = max(nbytes, _inflated_size(body, MAX_ARRAY_BYTES))
        out[name] = (tuple(shape), "c" if complex_ else kind, nbytes)
        where[name] = (first, min(pos, len(data)))
    return out, where


class _Arrays:
    """The arrays of a matrix file, read one at a time and only after their header (shape,
    type) is known: ``shape(key)``, ``nbytes(key)``, ``key in arrays``, ``arrays[key]``."""

    def __init__(self, path: Path, file: str):
        self.path, self.file, self._cache = path, file, {}
        suffix = path.suffix.lower()
        if suffix == ".npz":
            self.kind = "npz"
            self.headers = {}
            with zipfile.ZipFile(path) as z:
                for name in z.namelist():
                    if not name.endswith(".npy"):
                        continue
                    with z.open(name) as fh:
                        version = np.lib.format.read_magic(fh)
                        read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                                else np.lib.format.read_array_header_2_0)
                        shape, _, dtype = read(fh, max_header_size=10_000)
                    self.headers[name[:-4]] = (tuple(shape), dtype.kind,
                                               math.prod(shape) * dtype.itemsize)
        elif suffix == ".mat":
            self.kind = "mat"
            with open(path, "rb") as fh:
                self._data = fh.read()
            headers, self._where = _mat_headers(self._data)
            self.headers = {k: v for k, v in headers.items() if not k.startswith("__")}
        else:
            raise ModelError(f"unknown matrix file type '{path.suffix}'", file=file)

    def __contains__(self, key) -> bool:
        return key in self.headers

    def shape(self, key) -> tuple:
        return self.headers[key][0]

    def check_size(self, key, limit: int = MAX_ARRAY_BYTES) -> None:
        shape, _, nbytes = self.headers[key]
        if nbytes > limit:
            raise ModelError(f"'{key}' declares shape {shape} ({nbytes / 2 ** 20:,.0f} MiB once "
                             f"read), more than the {limit / 2 ** 20:,.0f} MiB allowed for it",
                             file=self.file, field=key)

    def __getitem__(self, key):
        if key not in self._cache:
            try:
                if self.kind == "npz":
                    with np.load(self.path, allow_pickle=False) as z:
                        self._cache[key] = z[key]
                else:           # that variable's element alone (loadmat inflates every one)
                    from scipy.io import loadmat
                    a, b = self._where[key]
                    one = io.BytesIO(self._data[:128] + self._data[a:b])
                    self._cache[key] = loadmat(one)[key]
            except Exception as exc:               # a corrupt member, an object array ...
                raise ModelError(f"cannot read array '{key}': {type(exc).__name__}: {exc}",
                                 file=self.file, field=key) from None
        return self._cache[key]

    def get(self, key, default=None):
        return self[key] if key in self else default


class _InMemory(dict):
    """Arrays built in memory (the LFT form's matrices) with the :class:`_Arrays` protocol: their
    sources were read through :class:`_Arrays`' checks, so their sizes need none."""

    def shape(self, key) -> tuple:
        return tuple(np.shape(self[key]))

    def check_size(self, key, limit: int = MAX_ARRAY_BYTES) -> None:
        return None


def load_matrices(path: str | Path) -> Engine:
    """Read a matrix model (``.npz`` or ``.mat``; format in the module docstring).

    Every array's header (shape, type) is read before its data: ``D B C E`` must have the
    shapes the names give (``N = len(variables)`` ...) and every other array at most
    :data:`MAX_ARRAY_BYTES`, so a small compressed file whose member would inflate to
    gigabytes is refused after reading a few hundred bytes of it.
    """
    path = Path(path)
    file = str(path)
    try:
        raw = _Arrays(path, file)
    except ModelError:
        raise
    except Exception as exc:                       # corrupt archive, bad MATLAB header ...
        raise ModelError(f"cannot read matrix file: {type(exc).__name__}: {exc}", file=file) \
            from None

    if is_lft(raw):                                # MATLAB / Julia delay model (LFT form)
        raw = _InMemory(lft_matrices(raw, file, decode_strings))

    def strings(key, default=None):
        if key not in raw:
            if default is None:
                raise ModelError(f"missing array '{key}'", file=file, field=key)
            return default
        raw.check_size(key)
        try:
            return decode_strings(raw[key])
        except TypeError as exc:
            raise ModelError(f"'{key}' must hold strings ({exc})", file=file, field=key) \
                from None

    def real(key, value):
        """A real numeric array (integers or floats; not text, complex or objects)."""
        a = np.asarray(value)
        if a.dtype.kind not in "iuf" and not (a.size == 0 and a.dtype.kind in "iufbUSO"):
            raise ModelError(f"'{key}' is not a real matrix (dtype {a.dtype})", file=file,
                             field=key)
        return a.astype(float)

    def matrix(key, shape):
        if key not in raw:
            if 0 in shape:
                return np.zeros(shape)
            raise ModelError(f"missing array '{key}'", file=file, field=key)
        declared = raw.shape(key)
        if math.prod(declared) != math.prod(shape):         # before the data are read
            raise ModelError(f"'{key}' has shape {declared}, expected {shape}", file=file,
                             field=key)
        a = real(key, raw[key])
        if a.size == 0 and 0 in shape:
            a = np.zeros(shape)
        if a.shape != shape:
            raise ModelError(f"'{key}' has shape {a.shape}, expected {shape}", file=file,
                             field=key)
        if not np.all(np.isfinite(a)):
            raise ModelError(f"'{key}' has non-finite entries", file=file, field=key)
        return a

    def text(key, default=""):
        vals = strings(key, [default])
        return " ".join(vals) if vals else default

    variables, inputs = strings("variables"), strings("inputs", [])
    n, k = len(variables), len(inputs)
    lvars, ldelays = strings("link_variables", []), strings("link_delays", [])
    if len(lvars) != len(ldelays):
        raise ModelError("link_variables and link_delays differ in length", file=file)
    dnames = strings("delay_names", [])
    if "taus" in raw:
        raw.check_size("taus")
    taus = np.atleast_1d(real("taus", raw.get("taus", np.zeros(0)))).ravel()
    if len(taus) != len(dnames):
        raise ModelError("delay_names and taus differ in length", file=file, field="taus")
    equations = strings("equations", [f"eq{i + 1}" for i in range(n)])
    all_names = variables + inputs
    for group, names in (("variables/inputs", all_names), ("equations", equations),
                         ("delay_names", dnames)):
        dup = {x for x in names if names.count(x) > 1}
        if dup:
            raise ModelError(f"duplicate name(s) {', '.join(sorted(dup))}", file=file,
                             field=group)
        if any(not x for x in names):
            raise ModelError("empty name", file=file, field=group)
    if len(equations) != n:
        raise ModelError(f"{len(equations)} equation names for {n} variables", file=file,
                         field="equations")
    for d, tau in zip(dnames, taus):
        if not (math.isfinite(tau) and tau > 0):
            raise ModelError(f"delay '{d}' = {tau:g} s must be finite and > 0", file=file,
                             field="taus", term=d)
    links = list(zip(lvars, ldelays))
    if len(set(links)) != len(links):
        raise ModelError("duplicate delay link", file=file, field="link_variables")
    for v, d in links:
        if v not in variables:
            raise ModelError(f"link variable '{v}' is not a variable", file=file,
                             field="link_variables", term=v)
        if d not in dnames:
            raise ModelError(f"link delay '{d}' is not in delay_names", file=file,
                             field="link_delays", term=d)
    D, B = matrix("D", (n, n)), matrix("B", (n, n))
    C, E = matrix("C", (n, len(links))), matrix("E", (n, k))
    cn, co, ci = (strings(x, []) for x in ("channel_names", "channel_outputs", "channel_inputs"))
    if not len(cn) == len(co) == len(ci):
        raise ModelError("channel_names/outputs/inputs differ in length", file=file,
                         field="channels")
    channels = {}
    for c, o, u in zip(cn, co, ci):
        if o not in variables:
            raise ModelError(f"channel output '{o}' is not a variable", file=file,
                             field=f"channels.{c}", term=o)
        if u not in inputs:
            raise ModelError(f"channel input '{u}' is not an input", file=file,
                             field=f"channels.{c}", term=u)
        channels[c] = Channel(c, o, u)
    gn, gd = strings("gas_path_names", []), strings("gas_path_delays", [])
    if len(gn) != len(gd):
        raise ModelError("gas_path_names and gas_path_delays differ in length", file=file)
    gas_paths = {}
    for g, ds in zip(gn, gd):
        ds = tuple(x for x in ds.replace(",", " ").split())
        for d in ds:
            if d not in dnames:
                raise ModelError(f"unknown delay '{d}'", file=file, field=f"gas_paths.{g}",
                                 term=d)
        gas_paths[g] = ds
    try:
        defaults = json.loads(text("selection", "{}") or "{}")
    except json.JSONDecodeError as exc:
        raise ModelError(f"'selection' is not JSON: {exc.msg}", file=file,
                         field="selection") from None
    except (RecursionError, ValueError) as exc:        # nesting, a 5,000-digit integer
        raise ModelError(f"'selection' is not readable JSON: {type(exc).__name__}", file=file,
                         field="selection") from None
    if not isinstance(defaults, dict):
        raise ModelError("'selection' must be a JSON object", file=file, field="selection")
    try:
        defaults = check_settings(defaults, file=file, block="selection")
    except SettingError as exc:
        raise ModelError(exc.problem, file=file, field=f"selection.{exc.field}") from None
    name, description = text("name", ""), text("description", "")
    # names a report shows: no control characters (a report cannot retitle the terminal)
    for field, names in (("variables", variables), ("inputs", inputs), ("equations", equations),
                         ("delay_names", dnames), ("channel_names", cn),
                         ("gas_path_names", gn), ("name", [name]), ("description", [description])):
        for x in names:
            bad = control_character(x, "\n\t\r" if field == "description" else "")
            if bad:
                raise ModelError(f"{show_value(x)} holds a control character ({bad})",
                                 file=file, field=field)
    # the file's own name stands in for a missing one (escaped: a name may not hold a newline)
    engine = Engine(name=name or printable(path.stem), variables=tuple(variables),
                    inputs=tuple(inputs), equations=tuple(equations), D=D, B=B, C=C, E=E,
                    links=tuple(Link(*l) for l in links), delays=dict(zip(dnames, taus)),
                    channels=channels, gas_paths=gas_paths, defaults=defaults,
                    description=description, source=file)
    check_coefficients(engine, file=file)
    check_channels(engine, file=file)
    check_regular(engine, file=file)
    return engine
