#!/usr/bin/env python3
"""Control for benches/storm.rs: shared-memory churn without iceoryx2 (create, size, map,
touch and unlink a 1 MiB file in /dev/shm in a loop) for SECONDS. usage: shm-churn.py SECONDS"""
import mmap, os, time, sys
end = time.time() + float(sys.argv[1]); n = 0
while time.time() < end:
    p = f"/dev/shm/churn-{os.getpid()}"
    fd = os.open(p, os.O_CREAT | os.O_RDWR, 0o600); os.ftruncate(fd, 1 << 20)
    m = mmap.mmap(fd, 1 << 20)
    for off in range(0, 1 << 20, 4096): m[off] = 1
    m.close(); os.close(fd); os.unlink(p); n += 1
print("churn rounds", n)
