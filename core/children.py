"""A function run in a child process that dies with its parent.

    >>> child = Child(fn, (a, b), "build-nerf")   # spawned now
    >>> child.result(timeout=600)                  # fn's return value, or its exception

The child is started with ``spawn`` (a fresh interpreter: no forked threads or locks of the
parent), gets ``SIGKILL`` when its parent dies (``PR_SET_PDEATHSIG``), and sends back
``("ok", value)`` or ``("error", exception)`` through a one-way pipe, so ``fn``, its
arguments and its result must pickle. A child that dies before it sends is an error, not a
wait. The matrix uses it for the NeRF sources it trains side by side and for compiling
kernels while they train (`validation.sources`, `validation.executors`).
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable
from typing import Any


def die_with_parent() -> None:  # pragma: no cover - runs in the child
    """Ask the kernel to kill this process when its parent dies (Linux; elsewhere none)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _main(conn, fn: Callable[..., Any], args: tuple) -> None:  # pragma: no cover - child
    die_with_parent()
    try:
        conn.send(("ok", fn(*args)))
    except BaseException as e:  # noqa: BLE001 - the parent raises it
        conn.send(("error", e))
        raise
    finally:
        conn.close()


class Child:
    """``fn(*args)`` in a spawned child named ``name``; `result` waits for it."""

    def __init__(self, fn: Callable[..., Any], args: tuple = (), name: str = "child") -> None:
        ctx = multiprocessing.get_context("spawn")
        self.name = name
        self._recv, send = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_main, args=(send, fn, args), daemon=True, name=name)
        self.proc.start()
        send.close()  # the parent keeps only the reading end: EOF once the child is gone

    @classmethod
    def attach(cls, proc, recv, name: str) -> Child:
        """A `Child` over a started process and the reading end of its pipe (the tests')."""
        self = cls.__new__(cls)
        self.name, self.proc, self._recv = name, proc, recv
        return self

    def result(self, timeout: float | None = None) -> Any:
        """What ``fn`` returned; its exception raised here; RuntimeError if the child died
        first; TimeoutError (the child killed) after ``timeout`` seconds."""
        try:
            if timeout is not None and not self._recv.poll(timeout):
                self.kill()
                raise TimeoutError(f"{self.name}: no result after {timeout:g} s")
            status, value = self._recv.recv()
        except EOFError:
            self.proc.join()
            raise RuntimeError(f"the process {self.name} died (exit {self.proc.exitcode}) "
                               f"before it sent its result") from None
        finally:
            self._recv.close()
        self.proc.join()
        if status == "error":
            raise value
        return value

    def kill(self) -> None:
        """Stop the child (its partial work is its own to clean up) and close the pipe."""
        self.proc.terminate()
        self.proc.join()
        self._recv.close()
