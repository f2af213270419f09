"""The video jobs' store and processes (``service.api.jobs``), on real folders: the bound
holds for processes admitting at once, deleted jobs are gone, finished ones expire, orphans
and jobs whose owner went away are cleaned up; a child process that dies is started again."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from service.api import jobs
from service.api.jobs import ChildLostError, ChildProcess, JobStore


def queued(job_id: str) -> dict:
    return {"id": job_id, "state": "queued", "phase": "queued", "created_at": time.time()}


def test_the_bound_holds_for_admissions_at_once(tmp_path):
    stores = [JobStore(tmp_path, 60, 60) for _ in range(8)]  # as if eight processes
    admitted = []

    def admit(store: JobStore) -> None:
        job_id, _ = store.reserve()
        if store.admit(job_id, queued(job_id), 3):
            admitted.append(job_id)

    threads = [threading.Thread(target=admit, args=(s,)) for s in stores]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(admitted) == 3 and stores[0].active() == 3


def test_a_deleted_job_is_gone_and_a_running_one_left_to_its_worker(tmp_path):
    store = JobStore(tmp_path, 60, 60)
    waiting, _ = store.reserve()
    store.admit(waiting, queued(waiting), 5)
    running, folder = store.reserve()
    store.admit(running, {**queued(running), "state": "running"}, 5)
    assert store.delete(waiting)["state"] == "cancelled"
    assert not store.folder(waiting).exists() and store.read(waiting) is None
    assert store.delete(running)["state"] == "cancelled"
    assert folder.exists() and store.read(running) is None  # its worker removes it
    assert store.deleted_at(running) is not None
    assert store.delete(running) is None and store.read("../etc") is None
    with pytest.raises(ValueError):
        store.folder("../../etc")


def test_update_only_if_keeps_a_later_state(tmp_path):
    store = JobStore(tmp_path, 60, 60)
    job_id, _ = store.reserve()
    store.admit(job_id, queued(job_id), 5)
    store.update(job_id, state="running")
    store.update(job_id, only_if="queued", phase="late")  # a sweeper's refresh, too late
    assert store.read(job_id)["state"] == "running" and store.read(job_id)["phase"] == "queued"


def test_sweeping_expires_finished_jobs_orphans_and_lost_ones(tmp_path):
    store = JobStore(tmp_path, ttl_s=10, stall_s=20)
    now = time.time()
    done, _ = store.reserve()
    store.admit(done, {**queued(done), "state": "done", "expires_at": now + 10}, 9)
    lost, _ = store.reserve()
    store.admit(lost, queued(lost), 9)
    held, _ = store.reserve()
    store.admit(held, queued(held), 9)
    orphan, _ = store.reserve()  # an upload that never finished
    store.sweep(now + 5, owned=frozenset({held}))
    assert all(store.folder(j).exists() for j in (done, lost, held, orphan))
    store.sweep(now + 25, owned=frozenset({held}))
    assert not store.folder(done).exists()
    assert store.read(lost)["state"] == "failed"
    assert store.read(lost)["error"]["code"] == "worker_lost"
    assert store.read(held)["state"] == "queued"
    store.sweep(now + jobs.ORPHAN_S + 60, owned=frozenset({held}))
    assert not store.folder(orphan).exists()


def _echo(conn, prefix: str) -> None:
    while (message := conn.recv()) is not None:
        if message == "hang":
            time.sleep(60)
        if message == "die":
            os._exit(3)
        conn.send(f"{prefix}{message}")


def test_a_child_that_dies_or_hangs_is_started_again():
    child = ChildProcess(_echo, ("echo: ",), "upright360-test-echo")
    try:
        assert child.call("a") == "echo: a"
        first = child.pid
        os.kill(first, signal.SIGKILL)  # dead while idle: started again for the next call
        time.sleep(0.2)
        assert child.call("b") == "echo: b" and child.pid != first
        with pytest.raises(ChildLostError, match="3"):  # dead during a call
            child.call("die")
        assert child.call("c") == "echo: c"
        with pytest.raises(ChildLostError, match="ended"):
            child.call("hang", timeout_s=1.0)
        assert child.call("d", keep_waiting=lambda: True) == "echo: d"
    finally:
        child.close()
    assert child.pid is None
