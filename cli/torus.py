"""``normaltools torus``: placeholder until its issue lands."""

from __future__ import annotations


def add_parser(subparsers):
    return None
