"""Typed errors of the fusion engine.

Every error names the variable, key or link it is about, so that a message in a
log (or a rejection counter in the ROS diagnostics) points at the bad input.
No error is ever repaired silently: the engine validates before it changes state.
"""


class FgddfError(Exception):
    """Base class of every error raised by :mod:`fgddf_ros`."""


class InputError(FgddfError, ValueError):
    """Bad numerical or structural input; the engine's state is unchanged."""


class ShapeError(InputError):
    """An array has the wrong shape for the variables it belongs to."""

    def __init__(self, what, expected, got):
        self.what = what
        self.expected = tuple(expected)
        self.got = tuple(got)
        super().__init__("%s: expected shape %s, got %s" % (what, self.expected, self.got))


class NonFiniteError(InputError):
    """An array holds NaN or infinite values."""

    def __init__(self, what):
        self.what = what
        super().__init__("%s: contains NaN or infinite values" % what)


class NotSymmetricError(InputError):
    """A matrix that must be symmetric is not (beyond round-off)."""

    def __init__(self, what, asymmetry):
        self.what = what
        self.asymmetry = float(asymmetry)
        super().__init__("%s: matrix is not symmetric (max |A - A^T| = %.3g)" % (what, asymmetry))


class NotPositiveDefiniteError(InputError):
    """A matrix that must be positive definite is not (Cholesky failed)."""

    def __init__(self, what):
        self.what = what
        super().__init__("%s: matrix is not positive definite" % what)


class UnknownVariableError(InputError, KeyError):
    """A variable is not part of the scope it was looked up in."""

    def __init__(self, variable, where):
        self.variable = variable
        self.where = where
        super().__init__("variable %r is not in %s" % (getattr(variable, "name", variable), where))

    def __str__(self):  # KeyError would otherwise quote the whole message
        return self.args[0]


class DuplicateVariableError(InputError):
    """A scope lists the same variable (or the same name) twice."""

    def __init__(self, name):
        self.name = name
        super().__init__("variable %r appears more than once in a scope" % (name,))


class ModelError(InputError):
    """A dynamics or measurement model is inconsistent with its variables."""


class PhaseError(FgddfError, RuntimeError):
    """An agent method was called out of its documented order within a step."""


class MessageError(InputError):
    """A fusion message was rejected; :attr:`reason` is a short counter key."""

    def __init__(self, reason, detail):
        self.reason = reason
        super().__init__("fusion message rejected (%s): %s" % (reason, detail))
