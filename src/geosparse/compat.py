"""Names from newer Pythons, for the oldest one the project supports (3.10).

``typing.Unpack`` (PEP 646/692) is new in 3.11; on 3.10 it comes from ``typing_extensions``, a
dependency on that version only. ``UNPACK_FORMS`` holds every spelling a caller may have used, so a
``**options: Unpack[T]`` declared with either module is recognised.
"""

from __future__ import annotations

import sys

if sys.version_info >= (3, 11):
    from typing import Unpack
else:  # pragma: no cover - exercised by `make test-oldest`
    from typing_extensions import Unpack


def _unpack_forms() -> tuple:
    forms = [Unpack]
    try:  # typing_extensions keeps an object of its own on some versions; accept it too
        import typing_extensions
    except ImportError:
        return tuple(forms)
    if typing_extensions.Unpack is not Unpack:
        forms.append(typing_extensions.Unpack)
    return tuple(forms)


#: The objects ``typing.get_origin(Unpack[T])`` can return, whichever module ``Unpack`` came from.
UNPACK_FORMS = _unpack_forms()

__all__ = ["UNPACK_FORMS", "Unpack"]
