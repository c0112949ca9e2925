"""Random variables as data, and ordered scopes that index them.

A :class:`Variable` is a value object (name, dimension, kind). Identity comes from
that metadata, as in GTSAM keys or fuse variables: two equal variables are the same
random variable. Variables are *never* encoded into strings ("T3_5") or matched by
substring; time is a separate field of :class:`Key`.

A :class:`Scope` is an ordered tuple of distinct variables with precomputed offsets.
It maps variables to slices or index arrays of the stacked state vector
:math:`\\chi = [v_1; v_2; \\dots]`.
"""
import enum
import numpy as np

from .errors import DuplicateVariableError, InputError, UnknownVariableError


class Kind(enum.Enum):
    """What a variable stands for; used for reporting and for model checks."""

    TARGET = "target"
    BIAS = "bias"
    POSE = "pose"
    LANDMARK = "landmark"
    OTHER = "other"


class Variable:
    """One random variable: a name, a dimension and a kind.

    Parameters
    ----------
    name : str
        Unique name in a scenario (``"T3"``, ``"S1"``, ``"r2"``). Used only as an
        identifier; never parsed.
    dim : int
        Number of scalar states.
    kind : Kind
        What it is; :class:`Kind` or its string value.
    """

    __slots__ = ("name", "dim", "kind", "_hash")

    def __init__(self, name, dim, kind=Kind.OTHER):
        if not isinstance(name, str) or not name:
            raise InputError("variable name must be a non-empty string, got %r" % (name,))
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
            raise InputError("variable %r: dim must be a positive integer, got %r" % (name, dim))
        try:
            kind = Kind(kind) if not isinstance(kind, Kind) else kind
        except ValueError:
            raise InputError("variable %r: unknown kind %r (known: %s)"
                             % (name, kind, ", ".join(k.value for k in Kind)))
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "dim", int(dim))
        object.__setattr__(self, "kind", kind)
        object.__setattr__(self, "_hash", hash((name, int(dim), kind)))

    def __setattr__(self, key, value):
        raise AttributeError("Variable is immutable")

    def __eq__(self, other):
        return (isinstance(other, Variable) and self.name == other.name
                and self.dim == other.dim and self.kind is other.kind)

    def __ne__(self, other):
        return not self == other

    def __hash__(self):
        return self._hash

    def __repr__(self):
        return "Variable(%r, %d, %s)" % (self.name, self.dim, self.kind.value)

    def __reduce__(self):
        return (Variable, (self.name, self.dim, self.kind.value))


class Key:
    """A variable at a time step: the node of a factor graph, as data.

    ``Key(T3, 5)`` is target 3 at step 5; its time is the integer ``step``, never a
    suffix of a string.
    """

    __slots__ = ("variable", "step")

    def __init__(self, variable, step):
        if not isinstance(variable, Variable):
            raise InputError("Key needs a Variable, got %r" % (variable,))
        object.__setattr__(self, "variable", variable)
        object.__setattr__(self, "step", int(step))

    def __setattr__(self, key, value):
        raise AttributeError("Key is immutable")

    def __eq__(self, other):
        return isinstance(other, Key) and self.variable == other.variable and self.step == other.step

    def __hash__(self):
        return hash((self.variable, self.step))

    def __repr__(self):
        return "Key(%s, %d)" % (self.variable.name, self.step)


class Scope:
    """An ordered set of distinct variables, with offsets into the stacked vector.

    Parameters
    ----------
    variables : iterable of Variable
        Order defines the layout. Names must be unique.

    Notes
    -----
    Scopes are immutable; index arrays of sub-scopes are cached, so indexing in the
    filter's hot path costs a dictionary lookup.
    """

    __slots__ = ("variables", "dim", "_offset", "_by_name", "_cache", "_hash")

    def __init__(self, variables=()):
        variables = tuple(variables)
        offset = {}
        by_name = {}
        o = 0
        for v in variables:
            if not isinstance(v, Variable):
                raise InputError("a scope holds Variables, got %r" % (v,))
            if v.name in by_name:
                raise DuplicateVariableError(v.name)
            by_name[v.name] = v
            offset[v] = o
            o += v.dim
        self.variables = variables
        self.dim = o
        self._offset = offset
        self._by_name = by_name
        self._cache = {}
        self._hash = hash(variables)

    # -- container protocol -------------------------------------------------
    def __iter__(self):
      
        return iter(self.variables)

    def __len__(self):
        return len(self.variables)

    def __contains__(self, v):
        return v in self._offset

    def __eq__(self, other):
        return isinstance(other, Scope) and self.variables == other.variables

    def __ne__(self, other):
        return not self == other

    def __hash__(self):
        return self._hash

    def __repr__(self):
        return "Scope(%s)" % ", ".join("%s[%d]" % (v.name, v.dim) for v in self.variables)

    def __reduce__(self):
        return (Scope, (self.variables,))

    @property
    def names(self):
        """Variable names in order."""
        return tuple(v.name for v in self.variables)

    @property
    def dims(self):
        """Variable dimensions in order."""
        return tuple(v.dim for v in self.variables)

    # -- lookups --------------------------------------------------------------
    def by_name(self, name):
        """The variable called exactly ``name`` (no substring matching)."""
        try:
            return self._by_name[name]
        except KeyError:
            raise UnknownVariableError(name, repr(self))

    def offset(self, v):
        """Start index of ``v`` in the stacked vector."""
        try:
            return self._offset[v]
        except KeyError:
            raise UnknownVariableError(v, repr(self))

    def slice(self, v):
        """The slice of ``v`` in the stacked vector."""
        o = self.offset(v)
        return slice(o, o + v.dim)

    def indices(self, variables):
        """Integer index array of ``variables`` (in the given order) in this scope."""
        key = variables.variables if isinstance(variables, Scope) else tuple(variables)
        idx = self._cache.get(key)
        if idx is None:
            parts = [np.arange(self.offset(v), self.offset(v) + v.dim) for v in key]
            idx = np.concatenate(parts) if parts else np.zeros(0, dtype=int)
            idx.setflags(write=False)
            self._cache[key] = idx
        return idx

    def block(self, variables):
        """A slice if ``variables`` are contiguous in this scope (in order), else an index array."""
        key = ("block",) + (variables.variables if isinstance(variables, Scope) else tuple(variables))
        b = self._cache.get(key)
        if b is None:
            idx = self.indices(key[1:])
            if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
                b = slice(int(idx[0]), int(idx[0]) + len(idx))
            else:
                b = idx
            self._cache[key] = b
        return b

    # -- set algebra (order preserving) ---------------------------------------
    def union(self, other):
        """This scope followed by the variables of ``other`` that it lacks."""
        extra = [v for v in other if v not in self._offset]
        for v in extra:
            if v.name in self._by_name:
                raise DuplicateVariableError(v.name)
        return Scope(self.variables + tuple(extra))

    def intersection(self, other):
        """Variables of this scope that are also in ``other``, in this scope's order."""
        return Scope(v for v in self.variables if v in other)

    def difference(self, other):
        """Variables of this scope that are not in ``other``."""
        return Scope(v for v in self.variables if v not in other)

    def require(self, variables, where=None):
        """Raise :class:`UnknownVariableError` unless every variable is in this scope."""
        for v in variables:
            if v not in self._offset:
                raise UnknownVariableError(v, where or repr(self))


def as_scope(variables):
  
    """Return ``variables`` as a :class:`Scope` (no copy if it already is one)."""
    return variables if isinstance(variables, Scope) else Scope(variables)
