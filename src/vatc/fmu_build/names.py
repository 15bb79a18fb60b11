"""Names that reach the FMU files, made safe for each target.

A scenario or model name is the user's text: it may hold ``../``, quotes, ``<&>``, control
characters or hundreds of characters. It reaches three targets, each with its own rules:

- XML text and attributes (``modelDescription.xml``): the XML library escapes ``<&>"``; what
  XML 1.0 cannot carry at all (control characters but tab, newline, carriage return) is
  replaced here by ``?``, and the length is capped (:func:`xml_text`);
- C identifiers (``modelIdentifier``, the FMI function prefix, file names of the binary):
  letters, digits and ``_``, starting with a letter, at most :data:`MAX_IDENTIFIER`
  characters (:func:`c_identifier`);
- C string literals and comments of the generated C (:func:`c_string`, :func:`c_comment`).
"""

from __future__ import annotations

import hashlib
import re

#: Longest modelIdentifier written (file systems allow 255 bytes for the binary's name).
MAX_IDENTIFIER = 64
#: Longest free text (model name, description) copied into modelDescription.xml.
MAX_TEXT = 200

_XML_BAD = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f\ud800-\udfff\ufffe\uffff]")


def xml_text(text: str, limit: int = MAX_TEXT) -> str:
    """``text`` with the characters XML 1.0 cannot hold replaced by ``?``, cut to ``limit``."""
    text = _XML_BAD.sub("?", str(text))
    return text if len(text) <= limit else text[: limit - 1] + "…"


def c_identifier(text: str, limit: int = MAX_IDENTIFIER) -> str:
    """A C identifier made from ``text``: runs of other characters become one ``_``.

    The result starts with a letter (``m_`` is put in front otherwise), and a name cut to
    ``limit`` ends in 8 hex digits of its SHA-256, so that two long names stay distinct.
    """
    ident = re.sub(r"[^A-Za-z0-9]+", "_", str(text)).strip("_") or "model"
    if not ident[0].isalpha():
        ident = "m_" + ident
    if len(ident) > limit:
        digest = hashlib.sha256(str(text).encode("utf-8", "surrogatepass")).hexdigest()[:8]
        ident = ident[: limit - 9].rstrip("_") + "_" + digest
    return ident


def c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8; non-printable bytes, ``"``, ``\\`` and ``?``
    escaped as octal, so that no trigraph, line break or early end can occur)."""
    out = []
    for byte in str(text).encode("utf-8", "replace"):
        ch = chr(byte)
        if 0x20 <= byte < 0x7F and ch not in '"\\?':
            out.append(ch)
        else:
            out.append(f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def c_comment(text: str, limit: int = MAX_TEXT) -> str:
    """``text`` for inside a C block comment: printable ASCII only, no ``*/``, one line."""
    text = "".join(ch if 0x20 <= ord(ch) < 0x7F else "?" for ch in str(text))
    text = text.replace("*/", "*?").replace("/*", "?*")
    return text if len(text) <= limit else text[: limit - 3] + "..."
