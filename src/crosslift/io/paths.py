"""Checks on the paths a command writes."""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import TypeAlias

from crosslift.errors import InputError

__all__ = ["StrPath", "refuse_output_over_input"]

#: a file name: a string or an ``os.PathLike`` (``pathlib.Path``)
StrPath: TypeAlias = str | os.PathLike


def refuse_output_over_input(output: StrPath, inputs: Iterable[StrPath | None]) -> None:
    """Refuse to write ``output`` when it is one of ``inputs`` (the same file, through any path
    or link): a command must not overwrite what it reads."""
    output = os.fspath(output)
    for src in inputs:
        if not src:
            continue
        src = os.fspath(src)
        same = (os.path.exists(output) and os.path.exists(src) and os.path.samefile(output, src)) or (
            os.path.realpath(output) == os.path.realpath(src))
        if same:
            raise InputError(f"the output {output} is the input {src}; choose another output name")
