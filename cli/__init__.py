"""The ``normaltools`` command line: thin wrappers that parse, call the public library, report."""
