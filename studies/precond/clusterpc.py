"""Study: every body solved together with its close neighbours (restricted additive Schwarz).

``ClusterPC`` starts from BodyBlockPC and then, for every body a with neighbours whose centres
lie closer than CLUSTER_DISTANCE (units of R, minimum image), solves the free-space saddle block
of the cluster {a} + neighbours exactly and keeps a's part (lambda_a, U_a).  Unlike
``pairpc.PairBlockPC`` (each body in at most one pair), every body sees all of its close
neighbours.  The question: with the whole near field inside the preconditioner, how many
iterations remain?  One rank; the clusters are factored densely, so it is slow for 125-blob
bodies in dense suspensions.

    PYTHONPATH=studies/precond CLUSTER_DISTANCE=2.6 python -m pyrmb tune -options_file runs/spheres.opts \
        -rmb_phi 0.1 -rmb_config studies/bench/states/sphere0.1.txt -rmb_allow_overlaps -mob_ksp_rtol 1e-6 \
        -rmb_tune_presets body_block,studies/precond/cluster.opts -rmb_tune_repeats 0 -rmb_tune_step 0

Results (iterations from a zero guess for the four bench states):
docs/numerics.md#what-limits-the-body-block-iterations.
"""

import os

import numpy as np

from pairpc import NearFieldPC, centre_geometry, group_block, solve_group

CLUSTER_DISTANCE = float(os.environ.get("CLUSTER_DISTANCE", "2.6"))


class ClusterPC(NearFieldPC):
    def rebuild(self, p):
        d, dist = centre_geometry(p)
        self.clusters = []
        for a in range(len(p.q)):
            near = [b for b in np.argsort(dist[a]) if b != a and dist[a, b] < CLUSTER_DISTANCE]
            if near:
                bodies = np.array([a] + near)
                self.clusters.append((bodies, group_block(p, bodies, d)))
        sizes = [len(b) for b, _ in self.clusters]
        print(
            f"# ClusterPC: d < {CLUSTER_DISTANCE} R: {len(sizes)} bodies with neighbours, "
            f"cluster sizes mean {np.mean(sizes) if sizes else 0:.2f}, max {max(sizes, default=0)}",
            flush=True,
        )

    def correct(self, s, g, lam, U):
        starts = self.problem.layout.body_blob_offsets
        parts = []
        for bodies, block in self.clusters:
            la, Ua = solve_group(block, s, g, bodies)
            a = bodies[0]
            parts.append((a, la[: 3 * (starts[a + 1] - starts[a])], Ua[:6]))
        for a, la, Ua in parts:  # restricted: only the cluster centre's part is kept
            lam[starts[a] : starts[a + 1]] = la.reshape(-1, 3)
            U[a] = Ua

    def view(self, pc, viewer):
        viewer.printfASCII(
            f"  study: every body with its neighbours (< {CLUSTER_DISTANCE} R) solved together\n"
        )
