"""One teacher pass per cache store at a time: an exclusive lock file beside the store.

Two passes writing the same store would interleave shards and race on the manifest. The lock is
an ``flock`` on ``<store>.lock``; the file records the holder (pid, host, start time, command) so
that a refused pass can say who holds it. The kernel drops the lock when its holder dies (also on
``kill -9``), so a lock left by a dead pass is stale by construction: the next pass takes it and
says whose it was. Locks on network file systems depend on the server honouring ``flock``.
"""
import fcntl
import json
import os
import os.path as osp
import socket
import sys
import time
from typing import Optional

__all__ = ['CacheBuildLock', 'CacheLockedError']


class CacheLockedError(RuntimeError):
    """Another live teacher pass holds the store's lock."""


class CacheBuildLock:
    """Exclusive, non-blocking lock of one semantic cache store.

    Use as a context manager, or :meth:`acquire` / :meth:`release`.

    Args:
        store_dir (str): the store the pass writes (``<semantic_cache.root>/<teacher slug>``);
            the lock file is ``<store_dir>.lock`` (outside the store, which ``--overwrite``
            deletes).

    Attributes:
        stale_holder (dict or None): after :meth:`acquire`, the record of a holder that had died
            without releasing (None if the lock was free and clean).
    """

    def __init__(self, store_dir: str):
        self.path = osp.abspath(store_dir).rstrip(os.sep) + '.lock'
        self.stale_holder: Optional[dict] = None
        self._fd: Optional[int] = None

    @staticmethod
    def _read(fd: int) -> Optional[dict]:
        os.lseek(fd, 0, os.SEEK_SET)
        raw = b''
        while True:
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            raw += chunk
        try:
            return json.loads(raw.decode()) if raw.strip() else None
        except (UnicodeDecodeError, ValueError):
            return dict(unreadable=raw[:200].decode(errors='replace'))

    def acquire(self) -> 'CacheBuildLock':
        """Take the lock or raise :class:`CacheLockedError` naming its holder."""
        if self._fd is not None:
            return self
        os.makedirs(osp.dirname(self.path), exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = self._read(fd)
                os.close(fd)
                raise CacheLockedError(
                    f'another teacher pass is writing this cache store: {self.path} is held by '
                    f'{self.describe(holder)}; wait for it to finish (or stop it) and rerun')
            # the previous holder may have removed the file between our open and our lock:
            # then we hold a lock on a deleted file, so start again on the current one
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self.stale_holder = self._read(fd)
        record = dict(pid=os.getpid(), host=socket.gethostname(),
                      started=time.strftime('%Y-%m-%d %H:%M:%S %z'), command=' '.join(sys.argv))
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, json.dumps(record).encode())
        os.fsync(fd)
        self._fd = fd
        return self

    def release(self) -> None:
        """Remove the lock file and drop the lock (unlink first: see :meth:`acquire`)."""
        if self._fd is None:
            return
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        finally:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    @staticmethod
    def describe(holder: Optional[dict]) -> str:
        """``pid 123 on host h since <time> (<command>)`` for the messages."""
        if not holder:
            return 'a process that has not written its record yet'
        if 'unreadable' in holder:
            return f'an unreadable record {holder["unreadable"]!r}'
        return (f'pid {holder.get("pid")} on host {holder.get("host")} since '
                f'{holder.get("started")} ({holder.get("command")})')

    def __enter__(self) -> 'CacheBuildLock':
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
