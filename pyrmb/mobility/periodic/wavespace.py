"""Wave-space part: FFT of the spread grids, k-space scaling with k = 0 dropped, inverse FFT.

With forward transforms normalised by 1/M^3 (mpi4py-fft's default) and the Gaussian gridding of
``gridding``, the grid velocity in k-space is, for blob species s,

    U_s(k) = sinc(k a_s) (1/eta) (1 + k^2/(4 xi^2)) exp(-(1 - eta_g) k^2/(4 xi^2))
             (I - kk/k^2)/k^2  sum_t sinc(k a_t) F_t(k),

where F_t is the transform of the grid of species t and exp(-eta_g k^2/(4 xi^2)) is carried by
the two Gaussians (sigma^2 = eta_g/(4 xi^2)).  Together with the interpolation factor h^3 this is
(1/(eta V)) sum_{k != 0} sinc(k a_i) sinc(k a_j) Hs(k) (I - kk/k^2)/k^2 e^{i k.r}.  The k = 0 mode
and the Nyquist planes are set to zero (the latter keeps the operator exactly symmetric; they
carry less than the tolerance because the grid resolves k_c = 2 xi sqrt(ln 1/tol)).

With the ES window (``es_window``) eta_g = 0 and the factor is divided by
Phi(kx)^2 Phi(ky)^2 Phi(kz)^2, Phi the window's Fourier transform: the screening
exp(-k^2/(4 xi^2)) (1 + k^2/(4 xi^2)) is then entirely in the k-space scaling.

The grid is slab-distributed along x by mpi4py-fft's PFFT on the given communicator (the
transformed array is distributed along y); on COMM_SELF it is the replicated-grid oracle.
"""

import math

import numpy as np
from numba import njit, prange
from mpi4py_fft import PFFT

from pyrmb.mobility.periodic.es_window import es_deconvolution

__all__ = ["WaveSpace"]


@njit(parallel=True, cache=True)
def _factors(kx, ky, kz, nyx, nyy, nyz, radii, xi, eta_g, eta, dx, dy, dz, base, sinc):
    """Per-mode scalar factor (0 at k = 0 and on Nyquist planes) and sinc(k a_s).

    dx, dy, dz: the window's deconvolution 1/Phi(k)^2 per axis (ones for the Gaussian).
    """
    inv4x2 = 0.25 / (xi * xi)
    for i in prange(kx.size):
        for j in range(ky.size):
            for l in range(kz.size):
                k2 = kx[i] * kx[i] + ky[j] * ky[j] + kz[l] * kz[l]
                if k2 == 0.0 or nyx[i] or nyy[j] or nyz[l]:
                    base[i, j, l] = 0.0
                    for s in range(radii.size):
                        sinc[s, i, j, l] = 0.0
                    continue
                k = math.sqrt(k2)
                q = k2 * inv4x2
                dec = dx[i] * dy[j] * dz[l]
                base[i, j, l] = (1.0 + q) * math.exp(-(1.0 - eta_g) * q) / (eta * k2) * dec
                for s in range(radii.size):
                    ka = k * radii[s]
                    sinc[s, i, j, l] = math.sin(ka) / ka


@njit(parallel=True, cache=True)
def _scale(fh, kx, ky, kz, base, sinc):
    ns = fh.shape[0]
    for i in prange(kx.size):
        for j in range(ky.size):
            for l in range(kz.size):
                b = base[i, j, l]
                if b == 0.0:
                    for s in range(ns):
                        for c in range(3):
                            fh[s, c, i, j, l] = 0.0
                    continue
                if ns == 1:
                    sn = sinc[0, i, j, l]
                    tx = fh[0, 0, i, j, l]
                    ty = fh[0, 1, i, j, l]
                    tz = fh[0, 2, i, j, l]
                    b *= sn * sn
                else:
                    tx = 0j
                    ty = 0j
                    tz = 0j
                    for s in range(ns):
                        sn = sinc[s, i, j, l]
                        tx += sn * fh[s, 0, i, j, l]
                        ty += sn * fh[s, 1, i, j, l]
                        tz += sn * fh[s, 2, i, j, l]
                k2 = kx[i] * kx[i] + ky[j] * ky[j] + kz[l] * kz[l]
                kf = (kx[i] * tx + ky[j] * ty + kz[l] * tz) / k2
                px = b * (tx - kx[i] * kf)
                py = b * (ty - ky[j] * kf)
                pz = b * (tz - kz[l] * kf)
                if ns == 1:
                    fh[0, 0, i, j, l] = px
                    fh[0, 1, i, j, l] = py
                    fh[0, 2, i, j, l] = pz
                else:
                    for s in range(ns):
                        sn = sinc[s, i, j, l]
                        fh[s, 0, i, j, l] = sn * px
                        fh[s, 1, i, j, l] = sn * py
                        fh[s, 2, i, j, l] = sn * pz


class WaveSpace:
    """Plans the distributed FFT of an M^3 grid once; ``apply`` maps spread grids to velocities.

    Parameters
    ----------
    comm : mpi4py communicator over which the grid is distributed (COMM_SELF: replicated).
    M, L : grid size and box side.  radii : species radii.  xi, eta_g, eta : see module doc.
    threads : FFTW threads (1 under MPI).
    es : (w, beta) of the ES window (eta_g is then 0), or None for the Gaussian.
    """

    def __init__(self, comm, M, L, radii, xi, eta_g, eta=1.0, threads=1, es=None):
        self.comm, self.M, self.L = comm, int(M), float(L)
        self.radii = np.asarray(radii, dtype=float)
        self.xi, self.eta_g, self.eta = float(xi), float(eta_g), float(eta)
        ns = self.radii.size
        self.fft = PFFT(
            comm,
            (M, M, M),
            axes=(0, 1, 2),
            dtype=float,
            backend="fftw",
            grid=(-1,),
            threads=threads,
            planner_effort="FFTW_ESTIMATE",
        )
        # FFTW_ESTIMATE: plans that do not depend on timings, so runs repeat bit for bit (restart)
        sin_, sout = self.fft.local_slice(False), self.fft.local_slice(True)
        self.x0, self.x1 = sin_[0].start, sin_[0].stop
        self.nx = self.x1 - self.x0
        kfull = np.fft.fftfreq(M, 1.0 / M)
        kr = np.arange(M // 2 + 1, dtype=float)
        dk = 2.0 * math.pi / L
        nyq = M % 2 == 0
        self.kx = dk * kfull[sout[0]]
        self.ky = dk * kfull[sout[1]]
        self.kz = dk * kr[sout[2]]
        self.nyx = (np.abs(kfull[sout[0]]) == M // 2) & nyq
        self.nyy = (np.abs(kfull[sout[1]]) == M // 2) & nyq
        self.nyz = (kr[sout[2]] == M // 2) & nyq
        oshape = self.fft.forward.output_array.shape
        self.fh = np.empty((ns, 3) + oshape, dtype=complex)
        self.base = np.empty(oshape)
        self.sinc = np.empty((ns,) + oshape)
        h = self.L / self.M
        if es is None:
            dec = [np.ones(k.size) for k in (self.kx, self.ky, self.kz)]
        else:
            dec = [es_deconvolution(k, h, es[0], es[1]) for k in (self.kx, self.ky, self.kz)]
        _factors(
            self.kx,
            self.ky,
            self.kz,
            self.nyx,
            self.nyy,
            self.nyz,
            self.radii,
            self.xi,
            self.eta_g,
            self.eta,
            dec[0],
            dec[1],
            dec[2],
            self.base,
            self.sinc,
        )
        self.timings = {}

    def forward(self, grid, g):
        """Transform the owned planes grid[:, g:g+nx, :, :, c] of every species and component."""
        for s in range(self.fh.shape[0]):
            for c in range(3):
                self.fft.forward(grid[s, g : g + self.nx, :, :, c], self.fh[s, c])

    def scale(self):
        _scale(self.fh, self.kx, self.ky, self.kz, self.base, self.sinc)

    def backward(self, grid, g):
        for s in range(self.fh.shape[0]):
            for c in range(3):
                grid[s, g : g + self.nx, :, :, c] = self.fft.backward(self.fh[s, c])

    def destroy(self):
        self.fft.destroy()
