"""Integer flag types for argparse, shared by the command line (``cli/``) and the bench's child process
(``bench/child.py``), which sits below ``cli/`` and may not import it."""

from __future__ import annotations

import argparse


def _integer(text: str, *, lo: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer. Received: {text!r}") from None
    if value < lo:
        raise argparse.ArgumentTypeError(f"expected an integer >= {lo}. Received: {text!r}")
    return value


def non_negative_int(text: str) -> int:
    return _integer(text, lo=0)


def positive_int(text: str) -> int:
    return _integer(text, lo=1)
