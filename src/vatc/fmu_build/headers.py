"""The FMI 2.0 headers shipped in ``sources/``: fmpy's copy, with the standard's prefix rules.

fmpy's ``c-code/fmi2Functions.h`` is the FMI 2.0.1 header with two blocks changed so that it
always exports the functions and ignores ``FMI2_FUNCTION_PREFIX`` (fmpy builds shared
libraries only). :func:`fmi_header` puts the standard's two blocks back: with
``FMI2_FUNCTION_PREFIX`` defined, every fmi2 function gets the prefix and no export
attribute (static linking of several FMUs into one program); without it, the plain names
are exported. The other two headers are fmpy's as they are.
"""

from __future__ import annotations

import re
from pathlib import Path

import fmpy

FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
#: fmpy's FMI 3.0 headers are the standard's as they are (FMI3_FUNCTION_PREFIX honoured).
FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")

# The FMI 2.0.1 standard's definitions of FMI2_Export and fmi2FullName.
_STANDARD_EXPORT = """/*
  Export FMI2 API functions on Windows and under GCC.
  If custom linking is desired then the FMI2_Export must be
  defined before including this file. For instance,
  it may be set to __declspec(dllimport).
*/
#if !defined(FMI2_Export)
  #if !defined(FMI2_FUNCTION_PREFIX)
    #if defined _WIN32 || defined __CYGWIN__
      /* Note: both gcc & MSVC on Windows support this syntax. */
      #define FMI2_Export __declspec(dllexport)
    #else
      #if __GNUC__ >= 4
        #define FMI2_Export __attribute__ ((visibility ("default")))
      #else
        #define FMI2_Export
      #endif
    #endif
  #else
    #define FMI2_Export
  #endif
#endif

/* Macros to construct the real function name
   (prepend function name by FMI2_FUNCTION_PREFIX) */
#if defined(FMI2_FUNCTION_PREFIX)
  #define fmi2Paste(a,b)     a ## b
  #define fmi2PasteB(a,b)    fmi2Paste(a,b)
  #define fmi2FullName(name) fmi2PasteB(FMI2_FUNCTION_PREFIX, name)
#else
  #define fmi2FullName(name) name
#endif
"""
_FMPY_BLOCKS = re.compile(
    r"/\*\s*\nExport FMI2 API functions.*?#define fmi2FullName\(name\) name\n", re.S
)


class HeaderError(RuntimeError):
    """fmpy's FMI 2.0 header is not the one this module knows how to restore."""


def fmi_headers_dir() -> Path:
    """fmpy's copy of the FMI headers (pinned with the installed fmpy)."""
    return Path(fmpy.__file__).parent / "c-code"


def fmi_header(name: str) -> str:
    """The text of FMI header ``name`` as shipped in an FMU's sources/."""
    text = (fmi_headers_dir() / name).read_text()
    if name != "fmi2Functions.h" or "fmi2PasteB" in text:
        return text  # already the standard's prefix rules
    restored, count = _FMPY_BLOCKS.subn(lambda _: _STANDARD_EXPORT, text)
    if count != 1:
        raise HeaderError(
            f"{fmi_headers_dir() / name}: the FMI2_Export/fmi2FullName blocks were not found"
        )
    return restored
