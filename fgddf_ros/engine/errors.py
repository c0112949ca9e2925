"""Typed errors of the fusion engine.

Every error names the variable, key or link it is about, so that a message in a
log (or a rejection counter in the ROS diagnostics) points at the bad input.
No error is ever repaired silently: the engine validates before it changes state.
"""


def _rebuilt(cls, args, state):
    """An error of class ``cls`` with its message ``args`` and attributes ``state``, without
    calling its ``__init__`` (whose arguments differ per class)."""
    e = cls.__new__(cls)
    e.args = args
    e.__dict__.update(state)
    return e


class FgddfError(Exception):
    """Base class of every error raised by :mod:`fgddf_ros`.

    :attr:`reason` is the short key under which a rejection caused by this error is
    counted (diagnostics, acks); each subclass names its own.

    Errors pickle whatever their constructor's arguments (a worker process of ``fgddf
    montecarlo`` / ``losssweep`` hands them back to the parent; an exception that cannot be
    unpickled there hangs ``multiprocessing.Pool``).
    """

    reason = "error"

    def __reduce__(self):
        return _rebuilt, (type(self), self.args, dict(self.__dict__))


class InputError(FgddfError, ValueError):
    """Bad numerical or structural input; the engine's state is unchanged."""

    reason = "invalid"


class ShapeError(InputError):
    """An array has the wrong shape for the variables it belongs to."""

    reason = "wrong_dims"

    def __init__(self, what, expected, got):
        self.what = what
        self.expected = tuple(expected)
        self.got = tuple(got)
        super().__init__("%s: expected shape %s, got %s" % (what, self.expected, self.got))


class NonFiniteError(InputError):
    """An array holds NaN or infinite values."""

    reason = "non_finite"

    def __init__(self, what):
        self.what = what
        super().__init__("%s: contains NaN or infinite values" % what)


class NotSymmetricError(InputError):
    """A matrix that must be symmetric is not (beyond round-off)."""

    reason = "not_symmetric"

    def __init__(self, what, asymmetry):
        self.what = what
        self.asymmetry = float(asymmetry)
        super().__init__("%s: matrix is not symmetric (max |A - A^T| = %.3g)" % (what, asymmetry))


class NotPositiveDefiniteError(InputError):
    """A matrix that must be positive definite is not (Cholesky failed)."""

    reason = "not_positive_definite"

    def __init__(self, what):
        self.what = what
        super().__init__("%s: matrix is not positive definite" % what)


class UnknownVariableError(InputError, KeyError):
    """A variable is not part of the scope it was looked up in."""

    reason = "unknown_variable"

    def __init__(self, variable, where):
        self.variable = variable
        self.where = where
        super().__init__("variable %r is not in %s" % (getattr(variable, "name", variable), where))

    def __str__(self):  # KeyError would otherwise quote the whole message
        return self.args[0]


class DuplicateVariableError(InputError):
    """A scope lists the same variable (or the same name) twice."""

    reason = "duplicate_variable"

    def __init__(self, name):
        self.name = name
        super().__init__("variable %r appears more than once in a scope" % (name,))


class ModelError(InputError):
    """A dynamics or measurement model is inconsistent with its variables."""

    reason = "model_error"


class PhaseError(FgddfError, RuntimeError):
    """An agent method was called out of its documented order within a step."""

    reason = "phase_error"


class MessageError(InputError):
    """A fusion message was rejected; :attr:`reason` is a short counter key."""

    def __init__(self, reason, detail):
        self.reason = reason
        super().__init__("fusion message rejected (%s): %s" % (reason, detail))
