"""Real-time scheduling of control loops (backend.rigs.realtime): every thread switched and restored, or
only the given ones; a clear error for a bad priority; nothing changes without the privilege."""

from __future__ import annotations

import os
import threading

import pytest

from backend.rigs.realtime import RealtimeScheduling, process_threads


def policies() -> dict[int, int]:
    return {tid: os.sched_getscheduler(tid) for tid in process_threads()}


def test_enter_switches_every_thread_and_leave_restores() -> None:
    stop = threading.Event()
    helper = threading.Thread(target=stop.wait)  # a second thread, like Zenoh's delivery threads
    helper.start()
    try:
        rt = RealtimeScheduling(10)
        if os.geteuid() != 0:
            assert rt.enter() is False and not rt.active
            return
        assert rt.enter() is True
        assert set(policies().values()) == {os.SCHED_FIFO}
        assert os.sched_getparam(0).sched_priority == 10
        rt.leave()
        assert set(policies().values()) == {os.SCHED_OTHER}
    finally:
        stop.set()
        helper.join()


def scheduler(tid: int) -> int | None:
    """A thread's policy, or None once it has ended (threads of earlier tests come and go)."""
    try:
        return os.sched_getscheduler(tid)
    except ProcessLookupError:
        return None


def test_only_the_given_threads() -> None:
    stop = threading.Event()
    helper = threading.Thread(target=stop.wait)  # a thread that must stay as it is
    helper.start()
    me = threading.get_native_id()
    try:
        assert helper.native_id is not None
        others = [t for t in process_threads() if t != me]
        assert helper.native_id in others
        rt = RealtimeScheduling(5, threads=[me])
        if os.geteuid() != 0:  # without the privilege nothing changes, and enter says so
            assert rt.enter() is False and os.sched_getscheduler(me) == os.SCHED_OTHER
            return
        assert rt.enter()
        try:
            assert os.sched_getscheduler(me) == os.SCHED_FIFO
            assert os.sched_getscheduler(helper.native_id) == os.SCHED_OTHER
            assert all(scheduler(t) in (os.SCHED_OTHER, None) for t in others)
        finally:
            rt.leave()
        assert os.sched_getscheduler(me) == os.SCHED_OTHER
    finally:
        stop.set()
        helper.join()


def test_priority_zero_is_off_and_out_of_range_is_refused() -> None:
    rt = RealtimeScheduling(0)
    assert rt.enter() is False and os.sched_getscheduler(0) == os.SCHED_OTHER
    with pytest.raises(ValueError, match="0 \\(off\\)"):
        RealtimeScheduling(120)
