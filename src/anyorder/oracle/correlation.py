"""The container map correlated with many footprints: scipy's FFT correlation with its spectra kept.

Candidate scoring sums the container's heights under an item's footprint at every
position, ``scipy.signal.correlate(heights, footprint, mode="valid")``, for each
orientation of the item on one map.  Through its FFT path scipy transforms both
arrays, multiplies the spectra and transforms back; the map's transform is the same
for every footprint of the same FFT size, and a footprint's the same on every map
of the container's size.  :class:`MapCorrelation` makes those calls itself (the
same functions on the same arrays in the same order), keeping the map's spectra for
one map and the footprints' across maps, so its answers are scipy's, float for
float; where scipy would not take the FFT path (its own size rule, asked once per
pair of shapes) or would reorder the arrays, it calls scipy.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from scipy import fft as sp_fft
from scipy import signal

_KERNEL_CACHE_SIZE = 256
# the spectrum of a footprint (reversed, as correlate hands it to convolve) by (id, FFT shape), holding the array
_KERNELS: OrderedDict[tuple[int, tuple[int, int]], tuple[np.ndarray, np.ndarray]] = OrderedDict()
# scipy's choice of method for a map and a footprint: a function of their shapes alone for float64 arrays
_METHODS: dict[tuple[tuple[int, ...], tuple[int, ...]], str] = {}


def _method(heights: np.ndarray, kernel: np.ndarray) -> str:
    key = (heights.shape, kernel.shape)
    method = _METHODS.get(key)
    if method is None:
        method = _METHODS[key] = signal.choose_conv_method(heights, kernel, mode="valid")
    return method


def _kernel_spectrum(footprint: np.ndarray, kernel: np.ndarray, fshape: tuple[int, int]) -> np.ndarray:
    key = (id(footprint), fshape)
    cached = _KERNELS.get(key)
    if cached is not None and cached[0] is footprint:
        _KERNELS.move_to_end(key)
        return cached[1]
    spectrum = sp_fft.rfftn(kernel, fshape, axes=[0, 1])
    _KERNELS[key] = (footprint, spectrum)  # holding the array keeps its id from being reused while cached
    while len(_KERNELS) > _KERNEL_CACHE_SIZE:
        _KERNELS.popitem(last=False)
    return spectrum


class MapCorrelation:
    """``scipy.signal.correlate(heights, footprint.astype(float), mode="valid")`` for many footprints, the same
    floats, with the map's spectra kept per FFT shape.

    Parameters
    ----------
    heights : (nx, ny) float
        The container map; it must not change while this object is used.

    Examples
    --------
    >>> heights = np.arange(48.0).reshape(8, 6) / 7.0
    >>> footprint = np.array([[True, False, True], [True, True, True]])
    >>> corr = MapCorrelation(heights)
    >>> bool(np.array_equal(corr(footprint), signal.correlate(heights, footprint.astype(float), mode="valid")))
    True
    """

    def __init__(self, heights: np.ndarray) -> None:
        self.heights = heights
        self._spectra: dict[tuple[int, int], np.ndarray] = {}

    def __call__(self, footprint: np.ndarray, source: np.ndarray | None = None) -> np.ndarray:
        """The correlation of the map with ``footprint`` (bool or float), ``mode="valid"``.

        ``source``: an array that lives as long as the footprint's values do (an item's bottom map, of which the
        footprint is the finite cells), under whose id the footprint's spectrum is kept across maps; without it,
        nothing is kept.
        """
        heights = self.heights
        kernel_values = np.asarray(footprint).astype(float)
        kernel = kernel_values[::-1, ::-1]  # what correlate hands to convolve (real: no conjugate)
        s1, s2 = heights.shape, kernel.shape
        if (len(s1) != 2 or len(s2) != 2 or heights.dtype != np.float64 or min(*s1, *s2) <= 1
                or s1[0] < s2[0] or s1[1] < s2[1] or _method(heights, kernel) != "fft"):
            return signal.correlate(heights, kernel_values, mode="valid")
        # fftconvolve's steps for two 2-d float arrays, no axis of length 1, the first the larger
        shape = (s1[0] + s2[0] - 1, s1[1] + s2[1] - 1)
        fshape = (sp_fft.next_fast_len(shape[0], True), sp_fft.next_fast_len(shape[1], True))
        first = self._spectra.get(fshape)
        if first is None:
            first = self._spectra[fshape] = sp_fft.rfftn(heights, fshape, axes=[0, 1])
        if source is None:
            second = sp_fft.rfftn(kernel, fshape, axes=[0, 1])
        else:
            second = _kernel_spectrum(source, kernel, fshape)
        full = sp_fft.irfftn(first * second, fshape, axes=[0, 1])[: shape[0], : shape[1]]
        # the centred "valid" part: from s2 - 1 along each axis, s1 - s2 + 1 long
        return full[s2[0] - 1 : s1[0], s2[1] - 1 : s1[1]].copy()
