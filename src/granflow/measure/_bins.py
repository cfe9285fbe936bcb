"""Histogram bins from products (private).

A value's bin is ``int((value - lo) / width)``. The compiled measurements form that quotient
with reciprocals instead (``(value - lo) * (1 / width)``, and ``a * (1 / b)`` for a value that is
itself a quotient ``a / b``), which is several times cheaper than a division; the product lies
within a few ulp of the quotient, so wherever it is farther than that from every bin edge it
names the quotient's bin, and where it is not the exact quotient decides
(:func:`product_bin` says which). The histograms are therefore exactly those of the quotients.
"""

from __future__ import annotations

from granflow._jit import njit

__all__ = ["ABOVE", "BELOW", "EDGE_SLACK", "UNDECIDED", "product_bin"]

#: margin to a bin edge, relative to the scale of the values (|value| + |lo| + |hi|) in bin
#: widths: some hundred times what a product can be off
EDGE_SLACK = 1e-13
BELOW, ABOVE, UNDECIDED = -1, -2, -3


@njit
def product_bin(q, nbins, slack):
    """The bin of the exact quotient q0 = (value - lo) / width, from ``q``, the same quotient
    formed from products (``|q - q0|`` well below ``slack``): a bin in [0, nbins), ``BELOW``
    or ``ABOVE`` the range, or ``UNDECIDED`` when q lies within ``slack`` of an edge (or is
    not finite), where only the exact quotient can tell."""
    if slack < q < nbins - slack:
        b = int(q)
        f = q - b
        if slack < f < 1.0 - slack:
            return b
        return UNDECIDED
    if q < -slack:
        return BELOW
    if nbins + slack < q < 1e300:  # (far from overflow, where the quotient might not be)
        return ABOVE
    return UNDECIDED
