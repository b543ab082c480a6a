"""The thread counts a PETSc command sets before numba and the BLAS load (pyrmb.__main__)."""

from pyrmb.__main__ import thread_counts


def test_several_ranks_get_one_numba_and_one_blas_thread_each():
    assert thread_counts({"OMPI_COMM_WORLD_SIZE": "2"}) == {
        "NUMBA_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
    }
    assert thread_counts({"PMI_SIZE": "4"}) == {"NUMBA_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def test_the_blas_follows_a_numba_count_the_user_or_the_campaign_set():
    assert thread_counts({"NUMBA_NUM_THREADS": "3"}) == {"OPENBLAS_NUM_THREADS": "3"}
    assert thread_counts({"OMPI_COMM_WORLD_SIZE": "2", "NUMBA_NUM_THREADS": "2"}) == {
        "OPENBLAS_NUM_THREADS": "2"
    }


def test_counts_the_user_set_are_kept():
    assert thread_counts({"OMPI_COMM_WORLD_SIZE": "2", "OMP_NUM_THREADS": "2"}) == {"NUMBA_NUM_THREADS": "1"}
    assert thread_counts({"NUMBA_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "2"}) == {}


def test_one_rank_with_nothing_set_keeps_every_default():
    assert thread_counts({}) == {}
    assert thread_counts({"OMPI_COMM_WORLD_SIZE": "1"}) == {}
