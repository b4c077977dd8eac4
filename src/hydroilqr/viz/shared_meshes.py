"""Each mesh once in a static Meshcat page: repeated mesh files are stored once and shared.

Drake's Meshcat sends a mesh file's whole text inside every ``set_object`` command that draws it:
a quadruped's four legs carry four copies of each leg mesh (Go1: 81 MB for 13 meshes, 59 MB of
them repeats of 4 files). :func:`share_repeated_meshes` walks each command's msgpack bytes,
replaces every large string that occurs more than once (a mesh file's text) by a short token,
stores the text once in a table in the page, and wraps the viewer's command handler so each
token is swapped back before the command is handled. Every command stays a ``data:`` URI of the
page: it still opens offline.
"""

from __future__ import annotations

import base64
import hashlib
import json
import re
import struct

#: Strings shorter than this (bytes) are left in place.
SHARED_MIN_BYTES = 4096
_TOKEN = "hydroilqr-shared:"
_COMMAND = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)')

# msgpack: header byte -> (kind, size of the length field) for the variable-length types.
_STR = {0xD9: 1, 0xDA: 2, 0xDB: 4}
_BIN = {0xC4: 1, 0xC5: 2, 0xC6: 4}
_EXT = {0xC7: 1, 0xC8: 2, 0xC9: 4}
_FIXED = {0xC0: 0, 0xC2: 0, 0xC3: 0, 0xCA: 4, 0xCB: 8, 0xCC: 1, 0xCD: 2, 0xCE: 4, 0xCF: 8,
          0xD0: 1, 0xD1: 2, 0xD2: 4, 0xD3: 8, 0xD4: 2, 0xD5: 3, 0xD6: 5, 0xD7: 9, 0xD8: 17}
_ARRAY = {0xDC: 2, 0xDD: 4}
_MAP = {0xDE: 2, 0xDF: 4}


def _length(data: bytes, at: int, size: int) -> int:
    return int.from_bytes(data[at: at + size], "big")


def _strings(data: bytes, at: int, found: list[tuple[int, int, int]]) -> int:
    """Walks one msgpack value from ``at``; appends (start, payload start, end) of every str of
    at least :data:`SHARED_MIN_BYTES`; returns where the value ends."""
    b = data[at]
    if b <= 0x7F or b >= 0xE0:
        return at + 1
    if 0xA0 <= b <= 0xBF:
        return at + 1 + (b & 0x1F)
    if 0x80 <= b <= 0x9F or b in _ARRAY or b in _MAP:
        if b <= 0x9F:  # fixmap (key and value per entry) or fixarray
            count, at = (b & 0x0F) * (2 if b <= 0x8F else 1), at + 1
        else:
            size = _ARRAY.get(b) or _MAP[b]
            count = _length(data, at + 1, size) * (2 if b in _MAP else 1)
            at += 1 + size
        for _ in range(count):
            at = _strings(data, at, found)
        return at
    if b in _STR:
        size = _STR[b]
        start, n = at + 1 + size, _length(data, at + 1, size)
        if n >= SHARED_MIN_BYTES:
            found.append((at, start, start + n))
        return start + n
    if b in _BIN:
        return at + 1 + _BIN[b] + _length(data, at + 1, _BIN[b])
    if b in _EXT:
        return at + 2 + _EXT[b] + _length(data, at + 1, _EXT[b])
    if b in _FIXED:
        return at + 1 + _FIXED[b]
    raise ValueError(f"not msgpack: byte {b:#x} at {at}")


def _packed_str(text: str) -> bytes:
    raw = text.encode()
    return (struct.pack(">BB", 0xD9, len(raw)) if len(raw) < 256 else
            struct.pack(">BH", 0xDA, len(raw))) + raw


def share_repeated_meshes(page: str) -> str:
    """``page`` with every large string repeated across its commands stored once (see module
    docstring); a page without repeats is returned unchanged."""
    commands = [(m, base64.b64decode(m.group(1))) for m in _COMMAND.finditer(page)]
    located, counts = [], {}
    for match, raw in commands:
        found: list[tuple[int, int, int]] = []
        try:
            _strings(raw, 0, found)
        except (ValueError, IndexError):
            found = []  # not a command this walker reads: left as it is
        keyed = [(s, p, e, hashlib.sha256(raw[p:e]).hexdigest()) for s, p, e in found]
        located.append((match, raw, keyed))
        for key in {k for *_, k in keyed}:
            counts[key] = counts.get(key, 0) + 1
    shared: dict[str, str] = {}
    pieces, last = [], 0
    for match, raw, keyed in located:
        repeated = [(s, p, e, k) for s, p, e, k in keyed if counts[k] > 1]
        if not repeated:
            continue
        out, cursor = [], 0
        for start, payload, end, key in repeated:
            token = f"{_TOKEN}{key[:24]}"
            try:
                shared.setdefault(token, raw[payload:end].decode("utf-8"))
            except UnicodeDecodeError:
                continue
            out += [raw[cursor:start], _packed_str(token)]
            cursor = end
        out.append(raw[cursor:])
        blob = base64.b64encode(b"".join(out)).decode()
        pieces += [page[last:match.start(1)], blob]
        last = match.end(1)
    if not shared:
        return page
    page = "".join([*pieces, page[last:]])
    table = "".join(f"hydroilqrShared[{json.dumps(t)}] = {_script_string(v)};\n"
                    for t, v in shared.items())
    first = page.index('fetch("data:application/octet-binary')
    return page[:first] + _SWAP_JS.replace("/*TABLE*/", table) + page[first:]


def _script_string(text: str) -> str:
    """A JavaScript string literal of ``text`` that is safe inside a <script> element."""
    return json.dumps(text).replace("</", "<\\/")


_SWAP_JS = """var hydroilqrShared = {};
/*TABLE*/(function () {
  // Put each shared mesh text back where its token stands before the viewer handles a command.
  const swap = (v) => {
    if (typeof v === "string") return Object.hasOwn(hydroilqrShared, v) ? hydroilqrShared[v] : v;
    if (v && typeof v === "object" && !ArrayBuffer.isView(v)) {
      for (const k of Object.keys(v)) v[k] = swap(v[k]);
    }
    return v;
  };
  const handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = (command) => handle(swap(command));
})();
"""
