"""Checks on the paths a command writes."""

from __future__ import annotations

import os

from crosslift.errors import InputError

__all__ = ["refuse_output_over_input"]


def refuse_output_over_input(output, inputs) -> None:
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
