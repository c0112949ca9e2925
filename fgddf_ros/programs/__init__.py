"""Layer 6, programs: the ``fgddf`` command line, ``make demo`` and ``make bench``. Nothing
imports from here.
"""
