"""What a kernel module needs of the `cython` module when it runs as plain Python and Cython is
not installed (swarm/kernel.py): its type names and decorators, which then do nothing. A
compiled module never reaches it; with Cython installed, its own pure-Python shadow answers."""

compiled = False
double = float
int = int  # noqa: A001 - the names are Cython's
bint = bool


def ccall(f):
    return f


def cfunc(f):
    return f


def inline(f):
    return f


def locals(**types):  # noqa: A001
    return lambda f: f


def returns(t):
    return lambda f: f
