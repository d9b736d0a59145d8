#!/usr/bin/env python3
"""How long this machine itself stops running us, measured the way a polling client feels it.

Sleeps 1 ms at a time for SECONDS and records every wake-up that came more than 2 ms late. On a
shared virtual machine the whole guest is sometimes not scheduled by its host (a stall no process
inside can avoid, and one the guest's steal counter may not show). A request that arrives during
such a stall waits for it, whatever server answers it, so the share of time lost to stalls bounds
the tail latency any server can reach here.

Prints one line: stalls=N lost_pct=<share of time in stalls> beyond10_pct=<share of time more than
10 ms into a stall, i.e. the share of uniformly arriving requests that must wait over 10 ms>
max_ms=<longest stall>.
"""
import sys
import time

seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
tick = 0.001
start = time.monotonic()
prev = start
stalls = []
while prev - start < seconds:
    time.sleep(tick)
    now = time.monotonic()
    late = now - prev - tick
    if late > 0.002:
        stalls.append(late)
    prev = now
span = prev - start
lost = sum(stalls)
beyond10 = sum(max(0.0, s - 0.010) for s in stalls)
print(
    f"stalls={len(stalls)} lost_pct={100 * lost / span:.2f} "
    f"beyond10_pct={100 * beyond10 / span:.2f} max_ms={1000 * max(stalls, default=0):.1f}"
)
