"""Write a model's (edited) XML document: atomically, never over an input, markers kept."""

from __future__ import annotations

import copy
from pathlib import Path

from lxml import etree

from ..atomic import atomic_write
from .parse import strip_private_attributes

__all__ = ["write_model", "document_bytes"]


def document_bytes(model) -> bytes:
    """The model's XML document as bytes (a copy without osimcal's bookkeeping attributes)."""
    tree = copy.deepcopy(model.document)
    strip_private_attributes(tree)
    return etree.tostring(tree, xml_declaration=True, encoding="UTF-8", pretty_print=False) + b"\n"


def write_model(model, path, *, inputs=()) -> Path:
    """Write `model.document` to `path` (temporary file, then rename).

    The source model file (and any `inputs`) is never overwritten.
    """
    path = Path(path)
    protected = [p for p in (model.path, *inputs) if p is not None]
    with atomic_write(path, "wb", inputs=protected) as handle:
        handle.write(document_bytes(model))
    return path
