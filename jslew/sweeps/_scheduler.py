"""Reaching a Dask scheduler: the address checked, the service asked who it is within
a time limit, then a `distributed.Client`.

`distributed.Client(address, timeout=...)` bounds the TCP connection but not the
handshake that follows it (`distributed.comm.core.connect` awaits the peer's reply
without a limit): at a service that accepts and says nothing, or answers garbage, it
waits for ever. So before opening the client the scheduler is asked for its
`identity` over one connection, the whole exchange bounded by the timeout (default
`DEFAULT_SCHEDULER_TIMEOUT`, distributed's own connect timeout); no answer in time,
an answer that cannot be read, or one from anything but a scheduler is one line
naming the address.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import json
import math
from pathlib import Path

from .._exceptions import InvalidInput

#: Seconds to connect and hear a scheduler's identity: distributed's own default
#: connect timeout (`distributed.comm.timeouts.connect`, 30 s).
DEFAULT_SCHEDULER_TIMEOUT = 30.0


def _known_schemes() -> list[str]:
    from distributed.comm import registry

    return sorted(registry.backends)


def check_address(address, field: str = "scheduler") -> str:
    """`address` if it is a Dask address `SCHEME://HOST:PORT` (or `HOST:PORT`, TCP)
    with a scheme distributed speaks; else `InvalidInput`, one line naming `field`
    (the option or key it came from) and the rule."""
    rule = "must be a Dask scheduler address tcp://HOST:PORT or a scheduler .json file"
    if not isinstance(address, str) or not address.strip():
        raise InvalidInput(f"{field} = {address!r}: {rule}")
    from distributed.comm.addressing import parse_address, parse_host_port

    scheme, loc = parse_address(address)
    known = _known_schemes()
    if scheme not in known:
        raise InvalidInput(
            f"{field} = {address!r}: scheme '{scheme}' is not one Dask speaks (known: "
            f"{', '.join(known)}); {rule}"
        )
    if scheme != "inproc":
        try:
            parse_host_port(loc)
        except ValueError as e:
            raise InvalidInput(f"{field} = {address!r}: {e}; {rule}") from None
    return address


def check_timeout(timeout, field: str = "scheduler_timeout") -> float:
    """`timeout` as seconds, finite and > 0; else `InvalidInput` naming `field`."""
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)):
        raise InvalidInput(f"{field} = {timeout!r}: must be a number of seconds")
    if not (math.isfinite(timeout) and timeout > 0):
        raise InvalidInput(f"{field} = {timeout!r}: must be finite and > 0 (seconds)")
    return float(timeout)


def scheduler_file_address(path: str | Path) -> str:
    """The scheduler address a Dask scheduler file (`dask scheduler --scheduler-file`)
    holds: a JSON object whose `address` is a Dask address. Refusals name the file
    and the field."""
    path = Path(path)
    if not path.is_file():
        raise OSError(f"{path}: no such Dask scheduler file")
    try:
        info = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as e:
        raise OSError(f"{path}: cannot read the Dask scheduler file ({e})") from None
    except json.JSONDecodeError as e:
        raise InvalidInput(
            f"{path}: not a Dask scheduler file (invalid JSON: {e}); a scheduler file is "
            "what `dask scheduler --scheduler-file` writes"
        ) from None
    if not isinstance(info, dict) or "address" not in info:
        raise InvalidInput(
            f"{path}: field 'address' is missing: a Dask scheduler file is a JSON object "
            "with the scheduler's address"
        )
    return check_address(info["address"], f"{path}: field 'address'")


async def _identify(address: str, timeout: float):
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _ask_identity(address: str, timeout: float):
    """The peer's `identity` reply; raises `TimeoutError` after `timeout` seconds."""

    def ask():
        return asyncio.run(asyncio.wait_for(_identify(address, timeout), timeout))

    # Its own thread and event loop: a caller may be inside a running loop (Jupyter).
    with concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="jslew-dask") as pool:
        return pool.submit(ask).result()


def probe_scheduler(address: str, timeout: float = DEFAULT_SCHEDULER_TIMEOUT) -> dict:
    """The identity of the Dask scheduler at `address`, heard within `timeout` seconds;
    `OSError` (no answer in time, connection refused) or `InvalidInput` (an answer
    that is not a scheduler's), one line naming the address."""
    try:
        info = _ask_identity(address, timeout)
    except (asyncio.TimeoutError, TimeoutError):
        raise OSError(
            f"no Dask scheduler answered at {address!r} within {timeout:g} s (is it a "
            "Dask scheduler? raise the limit with --scheduler-timeout / scheduler_timeout)"
        ) from None
    except OSError as e:
        raise OSError(f"cannot reach the Dask scheduler at {address!r}: {e}") from None
    except Exception as e:  # anything the peer's bytes make distributed's reader raise
        raise InvalidInput(
            f"{address!r} is not a Dask scheduler: its answer cannot be read as one "
            f"({type(e).__name__})"
        ) from None
    kind = info.get("type") if isinstance(info, dict) else None
    if kind != "Scheduler":
        raise InvalidInput(
            f"{address!r} is not a Dask scheduler: it answers as {kind or 'something else'}"
        )
    return info


def open_client(scheduler, timeout: float = DEFAULT_SCHEDULER_TIMEOUT):
    """`(client, own)`: a `distributed.Client` for `scheduler` (an address, a scheduler
    `.json` file, or a `Client`, used as it is), and whether it was opened here (and is
    to be closed by the caller). An address is checked and probed first
    (`probe_scheduler`), so a service that is not a scheduler is refused within
    `timeout` seconds."""
    from distributed import Client

    if isinstance(scheduler, Client):
        return scheduler, False
    timeout = check_timeout(timeout)
    if isinstance(scheduler, Path) or (
        isinstance(scheduler, str) and scheduler.strip().endswith(".json")
    ):
        address = scheduler_file_address(scheduler)
    else:
        address = check_address(scheduler)
    probe_scheduler(address, timeout)
    try:
        return Client(address, timeout=f"{timeout}s"), True
    except (OSError, TimeoutError) as e:
        raise OSError(f"cannot reach the Dask scheduler at {address!r}: {e}") from None
