"""``normaltools height2normal``: placeholder, being written."""


def add_parser(subparsers):
    return None
