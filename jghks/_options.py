"""Defaults that the stages and the command line share, importable without numpy or scipy (so
that `jghks --help` starts in a fraction of a second)."""

#: The 0-form star when none is asked for: the mixed Voronoi area, positive on every mesh (the
#: evidence for the choice is in :mod:`jghks.operators.laplacians`).
DEFAULT_HODGE0 = "mixed"
