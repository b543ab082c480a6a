"""``PeriodicRPY``: the periodic RPY mobility by positively split (spectral) Ewald, over MPI.

u = M f with M the RPY mobility of blobs in a cubic periodic box of side L, the k = 0 mode
dropped (zero box-averaged velocity).  M = real part (pairs within r_c, ``realspace``) + self
part + wave part (Gaussian gridding, FFT, k-space scaling, ``gridding`` and ``wavespace``).

Layouts (``grid=``):

- ``"distributed"`` (default): the grid is cut into x-slabs by PFFT over the communicator; the
  blobs travel to the rank that owns their slab (``decomposition.Migration``), are spread into the
  slab plus ghost planes, the ghost planes are added to their owners, transformed, scaled,
  transformed back, the ghosts filled, interpolated, and the velocities travel back.
- ``"replicated"``: every rank spreads its blobs onto the whole grid, an Allreduce sums the grids
  and every rank transforms the whole grid (the test oracle).

Real space: in the distributed layout each rank sums the pairs of the blobs of its slab, with
copies (halos) of the blobs within r_c + skin of the slab from the other ranks
(``decomposition.Halo``), positions once per configuration and forces at every product; the
velocities go back to the owners.  When a halo would cover the whole box (few planes per rank, or
the direct all-images sum of small boxes) and in the replicated layout, every rank sums its own
blobs and gathers all positions and forces (Allgatherv) instead.  The candidate pair list (within
r_c + skin) and this real-space layout are kept from one configuration to the next until some
blob has moved by half the skin relative to the mean displacement of all blobs (Verlet list,
docs/numerics.md#real-space-pair-lists); every configuration selects the pairs within r_c again,
so a kept list gives exactly the pairs and sums of a fresh build.  With ``bodies`` the pairs
inside one body are summed by ``rigid_pairs`` with fixed coefficients, on the blobs' owners.
"""

import numpy as np
from mpi4py import MPI

from pyrmb.errors import UserError
from pyrmb.bodies.layout import allgather_rows
from pyrmb.mobility.periodic import gridding
from pyrmb.mobility.periodic.es_window import es_weights
from pyrmb.mobility.periodic.report import Events, describe, view_text
from pyrmb.mobility.periodic.decomposition import GhostExchange, Halo, Migration, halo_rows
from pyrmb.mobility.periodic.parameters import WINDOWS, check_tolerance, choose_parameters
from pyrmb.mobility.periodic.pairlist import SKIN_OVER_RC, NeighbourList
from pyrmb.mobility.periodic.realspace import RealSpaceTable
from pyrmb.mobility.periodic.rigid_pairs import RigidPairs
from pyrmb.mobility.periodic.wavespace import WaveSpace
from pyrmb.mobility.periodic.xi_tuning import tune_xi

__all__ = ["PeriodicRPY"]


class PeriodicRPY:
    """Periodic RPY mobility of the blobs owned by this rank (collective methods).

    Parameters
    ----------
    comm : mpi4py communicator.
    L : box side.  radii : the distinct blob radii that will occur.  eta : viscosity.
    tol : relative tolerance of M f (-rmb_ewald_tol), in (0, 0.1].
    xi : Ewald splitting parameter (-rmb_ewald_xi); None chooses it from the blob density.
    grid : "distributed" or "replicated".
    n_blobs : total blob count, if known (parameters are otherwise chosen at the first update).
    threads : FFTW threads (default 1: two FFTW threads were slower on the 2-core machine).
    params : EwaldParameters to use as they are (None: chosen from tol).
    skin_over_rc : Verlet skin of the real-space pair list over r_c (None: SKIN_OVER_RC; 0 builds
        the list at every configuration).
    window : spreading window, "gaussian" or "es" (-rmb_ewald_window, docs/numerics.md#es-window).
    bodies : ``rigid_pairs.RigidBodies`` of the blobs (None: blobs only).  With cell lists the
        real-space pairs inside one body then have fixed coefficients
        (docs/numerics.md#pairs-inside-one-body); update's r must be the unwrapped positions.
    """

    def __init__(
        self,
        comm,
        L,
        radii,
        eta=1.0,
        tol=1e-6,
        xi=None,
        grid="distributed",
        n_blobs=None,
        threads=None,
        params=None,
        skin_over_rc=None,
        window="gaussian",
        bodies=None,
    ):
        if window not in WINDOWS:
            raise UserError(f"unknown Ewald window {window!r}: one of {', '.join(WINDOWS)}")
        self.window = window
        if grid not in ("distributed", "replicated"):
            raise UserError(f"unknown Ewald grid layout {grid!r}: distributed or replicated")
        check_tolerance(tol)
        self.comm, self.L, self.eta, self.tol, self.xi_opt = comm, float(L), float(eta), tol, xi
        self.radii = np.array(sorted(set(float(a) for a in np.atleast_1d(radii))))
        self.layout = grid
        self.threads = 1 if threads is None else int(threads)  # FFTW threads (measured: 1)
        self.params = None
        self.events = Events()
        self._ready = False
        self.skin_over_rc = SKIN_OVER_RC if skin_over_rc is None else float(skin_over_rc)
        self.list_builds = self.list_refreshes = 0
        self._fixed, self.bodies, self.rigid = params, bodies, None
        if params is not None:
            self._build(params)
        elif n_blobs is not None:
            self._setup(int(n_blobs))
        elif xi is not None:  # a given xi is checked against L now
            choose_parameters(self.L, self.radii, tol, 1, eta, xi, memory_limit=float("inf"), window=window)

    # ------------------------------------------------------------------ set-up
    def _setup(self, n_total):
        rep = self.layout == "replicated"
        args = (self.L, self.radii, self.tol, n_total, self.eta, self.xi_opt)
        p = choose_parameters(*args, nranks=self.comm.size, replicated=rep, window=self.window)
        q = self.params
        if q is not None and (p.M, p.P, p.xi, p.beta) == (q.M, q.P, q.xi, q.beta):
            self.params = p
            return
        self._build(p)

    def _build(self, p):
        """Tables, FFT plan, ghost maps and grid for the parameters p."""
        rep = self.layout == "replicated"
        self.params = p
        table = RealSpaceTable(self.radii, p.xi, p.r_c * 1.001 + 1e-12, self.eta)
        self.nlist = NeighbourList(table, self.L, p.r_c, self.eta, skin=self.skin_over_rc * p.r_c)
        self._list_at = None  # (positions, counts) of the last list build
        on = self.bodies is not None and self.nlist.nc >= 3  # cell lists: minimum images only
        on = on and self.bodies.extent <= self.L - self.nlist.r_list
        self.rigid = RigidPairs(self.bodies, table, p.r_c, self.eta, self._species) if on else None
        self.halo = self.rmig = None
        if getattr(self, "wave", None) is not None:
            self.wave.destroy()
        wcomm = MPI.COMM_SELF if rep else self.comm
        es = (p.P, p.beta) if p.window == "es" else None
        self.wave = WaveSpace(
            wcomm, p.M, self.L, self.radii, p.xi, p.eta_g, self.eta, threads=self.threads, es=es
        )
        self.g = p.P // 2  # ghost planes: a blob's nodes lie within P // 2 of its nearest one
        if not rep:
            self.ghosts = GhostExchange(self.comm, p.M, self.wave.x0, self.wave.x1, self.g)
            slabs = self.slabs = self.comm.allgather((self.wave.x0, self.wave.x1))
            self.plane_owner = np.empty(p.M, dtype=np.int64)
            for q, (a, b) in enumerate(slabs):
                self.plane_owner[a:b] = q
        ns = self.radii.size
        nxg = p.M if rep else self.wave.nx + 2 * self.g
        self.grid = np.zeros((ns, nxg, p.M, p.M, 3))

    def _species(self, radius):
        radius = np.asarray(radius, dtype=float)
        sp = np.searchsorted(self.radii, radius)
        sp = np.clip(sp, 0, self.radii.size - 1)
        lo = np.clip(sp - 1, 0, self.radii.size - 1)
        closer = np.abs(self.radii[lo] - radius) < np.abs(self.radii[sp] - radius)
        sp = np.where(closer, lo, sp)
        if radius.size and np.max(np.abs(self.radii[sp] - radius) / self.radii[sp]) > 1e-10:
            raise ValueError(f"blob radius not among the declared radii {self.radii.tolist()}")
        return sp.astype(np.int64)

    # ------------------------------------------------------------------ interface
    def update(self, r, radius):
        """New configuration: r (n_local, 3) positions, radius (n_local,) blob radii."""
        r = np.asarray(r, dtype=float).reshape(-1, 3)
        n = r.shape[0]
        self.counts = self.comm.allgather(n)
        self.n_total = int(sum(self.counts))
        if self._fixed is None and (self.params is None or self.params.n_blobs != self.n_total):
            self._setup(self.n_total)
        p = self.params
        L = self.L
        sp = self._species(radius)
        xw = r - L * np.floor(r / L)
        xw[xw >= L] -= L
        self.n_local, self.sp, self.r = n, sp, r.copy()
        if self.rigid is not None:
            self.rigid.configure(self.r)
        ev = self.events
        if self.layout == "replicated":
            ev.begin("spread")
            self.w, self.idx, centre = self._weights(xw)
            self.wsp = sp
            self.order, self.bstart = gridding.colour_blocks(
                centre, p.M, p.P, gridding.node_key(self.idx, p.P)
            )
            ev.end("spread")
            xt, st = xw, sp
        else:
            centre = np.floor(xw[:, 0] / p.h + 0.5).astype(np.int64) % p.M
            ev.begin("comm")
            self.mig = Migration(self.comm, self.plane_owner[centre])
            xt = self.mig.forward(xw)
            st = self.wsp = self.mig.forward(sp)
            ev.end("comm")
            ev.begin("spread")
            self.w, self.idx, cm = self._weights(xt, x0=self.wave.x0, wrap_x=False)
            loc = cm - self.wave.x0
            if xt.shape[0] and (loc.min() < 0 or loc.max() >= self.wave.nx):
                raise RuntimeError("blob migrated to a rank that does not own its plane")
            self.order, self.bstart = gridding.colour_blocks(
                loc, self.wave.nx, p.P, gridding.node_key(self.idx, p.P)
            )
            ev.end("spread")
        self._real_space(xw, sp, xt, st)
        self._ready = True

    def pairs_total(self):
        """Real-space pairs within r_c over all ranks, the fixed ones inside bodies included (collective)."""
        n_rigid = self.rigid.n_pairs if self.rigid is not None else 0
        return int(self.comm.allreduce(self.nlist.n_pairs + n_rigid))

    def _weights(self, x, x0=0, wrap_x=True):
        """Window weights, node indices and nearest x-nodes of blobs x (n, 3) (``gridding``)."""
        p = self.params
        if p.window == "es":
            return es_weights(x, self.L, p.M, p.P, p.beta, x0=x0, wrap_x=wrap_x)
        return gridding.gaussian_weights(x, self.L, p.M, p.P, p.sigma, x0=x0, wrap_x=wrap_x)

    def _real_space(self, xw, sp, xt, st):
        """The real-space pair list of the new configuration.

        Real-space pair list of the new configuration: a fresh build, or a refresh of the
        candidate list when no blob has moved by skin/2 since its build, less the mean
        displacement of all blobs (same blobs on the same
        ranks: the real-space layout is the one of the build, docs/numerics.md#real-space-pair-lists).

        In the distributed layout each rank sums the pairs of the blobs of its slab (at the
        build), with halos of the blobs within r_c + skin of the slab; when a halo would cover
        the whole box, and in the replicated layout, each rank sums its own blobs with all blobs
        gathered.

        Parameters
        ----------
        xw : (n_local, 3) float array, own blob positions wrapped into [0, L).
        sp : (n_local,) int array, their radius species.
        xt, st : positions (n_t, 3) and species (n_t,) of the blobs migrated to this rank's slab
            (distributed layout; the replicated layout passes xw, sp).
        """
        ev, L, nl, p = self.events, self.L, self.nlist, self.params
        ref = self._list_at
        reuse = False
        if ref is not None and ref[1] == self.counts:
            d = xw - ref[0]
            d -= L * np.rint(d / L)  # displacement at its minimum image
            d -= self.comm.allreduce(d.sum(axis=0)) / self.n_total  # less the common translation
            moved = float(np.sqrt(np.max(np.einsum("ij,ij->i", d, d), initial=0.0)))
            reuse = 2.0 * self.comm.allreduce(moved, op=MPI.MAX) < nl.skin
        ev.begin("comm")
        if reuse and self.halo is not None:
            xr = self.rmig.forward(xw) if self.rmig is not None else xw
            xs = np.concatenate([xr, self.halo.forward(xr)])
        elif reuse:
            xr = xw
            xs = allgather_rows(self.comm, xw, self.counts)
        else:
            gid = int(sum(self.counts[: self.comm.rank])) + np.arange(xw.shape[0], dtype=np.int64)
            self.halo = self.rmig = None
            send = None
            reusable = nl.skin > 0.0
            if self.layout == "distributed" and nl.nc >= 3:
                send = halo_rows(xt, self.slabs, p.h, nl.r_list, L, self.comm.rank)
                if send is None:  # the skin's halo would cover the box
                    send = halo_rows(xt, self.slabs, p.h, p.r_c, L, self.comm.rank)
                    reusable = False
            use_halo = (
                self.comm.allreduce(send is not None, op=MPI.LAND) if self.layout == "distributed" else False
            )
            reusable = self.comm.allreduce(reusable, op=MPI.LAND)
            if use_halo:
                self.halo = Halo(self.comm, send)
                self.rmig = self.mig
                gr = self.mig.forward(gid)
                xr, sr = xt, st
                xs = np.concatenate([xt, self.halo.forward(xt)])
                ss = np.concatenate([st, self.halo.forward(st)])
                skey = np.concatenate([gr, self.halo.forward(gr)])
                gt = np.arange(xt.shape[0], dtype=np.int64)
                tg = gr
            else:
                xr, sr = xw, sp
                xs = allgather_rows(self.comm, xw, self.counts)
                ss = allgather_rows(self.comm, sp, self.counts)
                skey = None  # the sources are in global order
                gt = tg = gid
        ev.end("comm")
        ev.begin("real")
        if reuse:
            nl.refresh(xr, xs)
            self.list_refreshes += 1
        else:
            bb = self.bodies.blob_body if self.rigid is not None else None
            ids = {} if bb is None else {"tbody": bb[tg], "sbody": bb if skey is None else bb[skey]}
            nl.build(xr, gt, sr, xs, ss, skey, **ids)
            self._list_at = (xw.copy(), list(self.counts)) if reusable else None
            self.list_builds += 1
        ev.end("real")

    def apply(self, f):
        """The product u = M f for the blobs of this rank: f (n_local, 3) -> u (n_local, 3)."""
        if not self._ready:
            raise RuntimeError("PeriodicRPY.apply called before update")
        f = np.ascontiguousarray(np.asarray(f, dtype=float).reshape(-1, 3))
        ev = self.events
        rep = self.layout == "replicated"
        ev.begin("comm")
        fm = f if rep else self.mig.forward(f)
        if self.halo is not None:
            fr = fm if self.rmig is self.mig else self.rmig.forward(f)
            fs = np.concatenate([fr, self.halo.forward(fr)])
        else:
            fr = f
            fs = allgather_rows(self.comm, f, self.counts)
        ev.end("comm")
        ev.begin("real")
        u = self.nlist.apply(fr, fs)
        ev.end("real")
        u = self._wave_part(fm, u)
        if self.rigid is not None:
            ev.begin("real")
            self.rigid.add(f, u)
            ev.end("real")
        ev.n_apply += 1
        return u

    def _wave_part(self, fm, u):
        """Add the wave part to u, the real part of the targets, both back on the blobs' owners."""
        ev, p = self.events, self.params
        rep = self.layout == "replicated"
        ev.begin("spread")
        grid = self.grid
        grid.fill(0.0)
        gridding.spread(self.order, self.bstart, self.w, self.idx, self.wsp, fm, grid)
        ev.end("spread")
        ev.begin("comm")
        if rep:
            if self.comm.size > 1:
                self.comm.Allreduce(MPI.IN_PLACE, grid, op=MPI.SUM)
            g = 0
        else:
            self.ghosts.add(grid)
            g = self.g
        ev.end("comm")
        ev.begin("fft")
        self.wave.forward(grid, g)
        ev.end("fft")
        ev.begin("scale")
        self.wave.scale()
        ev.end("scale")
        ev.begin("fft")
        self.wave.backward(grid, g)
        ev.end("fft")
        if not rep:
            ev.begin("comm")
            self.ghosts.fill(grid)
            ev.end("comm")
        ev.begin("interp")
        uw = gridding.interpolate(self.order, self.w, self.idx, self.wsp, grid, p.h)
        ev.end("interp")
        if rep:
            u += uw
        elif self.halo is not None and self.rmig is self.mig:
            u += uw  # real and wave parts on the same blobs
            ev.begin("comm")
            u = self.mig.backward(u)
            ev.end("comm")
        else:
            ev.begin("comm")
            if self.halo is not None:
                u = self.rmig.backward(u)
            uw = self.mig.backward(uw)
            ev.end("comm")
            u += uw
        return u

    def describe(self):
        """Chosen parameters, pair counts and predicted cost split (-rmb_ewald_view; collective)."""
        return describe(self)

    def view(self):
        """Human-readable lines of ``describe()`` (for -rmb_ewald_view), on every rank."""
        return view_text(self.describe())

    def forget_lists(self):
        """Make the next update build the real-space pair list afresh (for timing a build)."""
        self._list_at = None

    def timings(self, reset=False):
        """Accumulated seconds per phase on this rank and the number of products."""
        return self.events.read(reset)

    @classmethod
    def tune(cls, comm, L, radii, r, radius, eta=1.0, tol=1e-6, **kw):
        """(backend of the cheapest timed step, table) over a few xi at fixed tol: ``xi_tuning.tune_xi``.

        Keywords factors (default (0.7, 0.85, 1, 1.2, 1.45)), repeats (3); the others go to the constructor.
        """
        return tune_xi(cls, comm, L, radii, r, radius, eta, tol, **kw)

    def destroy(self):
        if getattr(self, "wave", None) is not None:
            self.wave.destroy()
            self.wave = None
