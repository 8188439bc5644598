"""What a kernel module needs of the `cython` module when it runs as plain Python and Cython is
not installed (swarm/kernel.py): its type names and decorators, which then do nothing. A
compiled module never reaches it; with Cython installed, its own pure-Python shadow answers."""

compiled = False


class _Scalar(type):
    """A C type's name that can also be subscripted, as `cython.double[:, ::1]` (a typed
    memoryview) is in a declaration."""

    def __getitem__(cls, item):
        return cls


class double(float, metaclass=_Scalar):  # noqa: N801 - the names are Cython's
    pass


class Py_ssize_t(int, metaclass=_Scalar):  # noqa: N801
    pass


class uchar(int, metaclass=_Scalar):  # noqa: N801
    pass


int = int  # noqa: A001
bint = bool


def boundscheck(flag):
    return lambda f: f


wraparound = boundscheck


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
