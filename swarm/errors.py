"""The one error type for bad user input: the CLI prints its message on one line and exits 2."""


class InputError(ValueError):
    """Bad input (a file, a flag, a matrix); the message names the bad field."""
