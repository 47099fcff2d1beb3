"""Reading the sim link: the newest sample is the one stepped on (docs/architecture.md §2,
"Loop order and budgets").

In lockstep the sim has one sample out at a time, but a vehicle loop held up (a loaded machine,
a flood) can find several datagrams waiting: the sim's stall resends of the same sample, or a
free-running sim's samples. :func:`poll_newest` reads every datagram waiting, then hands them
over in arrival order with ``step`` true only for the last sample among them: an older sample
is never replayed as if current (its GPS, battery and RC frames are still read, in order), and
answering the newest one answers the lockstep (the sim waits for ``time_usec >= t``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from autopilot.service.links import UDP_MAX

if TYPE_CHECKING:
    from autopilot.service.links import Endpoint

MAX_DATAGRAMS = 64
HIL_SENSOR_ID = 107


def is_sample(data: bytes) -> bool:
    """A MAVLink 2 datagram that starts with a HIL_SENSOR (no parsing)."""
    return len(data) > 12 and data[0] == 0xFD and data[7] == HIL_SENSOR_ID and not data[8] | data[9]


def poll_newest(
    link: Endpoint,
    fast: Callable[[bytes, object, bool], bool],
    slow: Callable[[object, object], None],
    peer: Callable[[object], bool],
) -> int:
    """Read what the UDP ``link`` holds; ``fast(datagram, addr, step)`` takes a datagram first
    (True = handled), ``slow(msg, addr)`` gets pymavlink's parse of the rest; ``peer(addr)``
    tells the sim's samples from others (a stray sample never hides the sim's). Returns how
    many of the sim's samples were passed over (older than the newest)."""
    recv = link.udp.recvfrom  # type: ignore[union-attr]
    try:
        first = recv(UDP_MAX)
    except (BlockingIOError, InterruptedError):
        return 0
    except OSError:
        return 0
    batch = [first]
    for _ in range(MAX_DATAGRAMS - 1):
        try:
            batch.append(recv(UDP_MAX))
        except (BlockingIOError, InterruptedError):
            break
        except OSError:
            break
    newest = len(batch) - 1
    if newest:  # several: the last sample among them is the one to step on
        while newest > 0 and not (is_sample(batch[newest][0]) and peer(batch[newest][1])):
            newest -= 1
    skipped = 0
    stats = link.stats
    for i, (data, addr) in enumerate(batch):
        step = i >= newest
        if not step and is_sample(data) and peer(addr):
            skipped += 1
        if fast(data, addr, step):
            stats.received += 1
            continue
        for msg in link.parse_datagram(data):
            slow(msg, addr)
    return skipped
