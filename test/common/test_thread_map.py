"""ThreadMap: results in the items' order, inline for one thread, errors raised in the caller."""

import threading

import pytest

from salt_common.thread_map import ThreadMap


def test_results_keep_the_items_order_on_threads() -> None:
    seen = set()

    def work(i: int) -> int:
        seen.add(threading.current_thread().name)
        return i * i

    mapper = ThreadMap(2)
    assert mapper.map(work, range(20)) == [i * i for i in range(20)]
    assert any(name.startswith("salt-map") for name in seen)
    mapper.close()
    assert mapper.map(work, [3, 4]) == [9, 16]  # a closed map starts its threads again
    mapper.close()


def test_one_thread_runs_inline() -> None:
    names = ThreadMap(1).map(lambda _: threading.current_thread().name, range(3))
    assert names == [threading.current_thread().name] * 3


def test_an_error_in_a_job_reaches_the_caller() -> None:
    def work(i: int) -> int:
        if i == 2:
            raise ValueError("job 2")
        return i

    with pytest.raises(ValueError, match="job 2"):
        ThreadMap(2).map(work, range(4))


def test_threads_are_validated() -> None:
    with pytest.raises(ValueError, match="threads=0"):
        ThreadMap(0)
