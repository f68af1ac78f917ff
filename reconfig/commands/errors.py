"""The error every command raises for a bad argument or input file (exit status 2 at the CLI)."""


class InputError(ValueError):
    """A bad command-line argument or input file; the message says which."""
