"""A flooder for test_hostile.py: junk datagrams, at full rate, to every UDP port that a tree of processes holds.

Usage: ``python flood_child.py ROOT_PID``. Until its stdin ends, it scans the tree of ROOT_PID (ROOT_PID and
its descendants, by the parent pids of /proc/PID/stat; itself left out) every :data:`RESCAN_S`, finds the
UDP sockets (IPv4 and IPv6, bound to any address) of those processes (their descriptors' inodes in
/proc/net/udp, udp6), and sends random bytes to each port on loopback as fast as it can. Then it prints one
JSON line: ``{"ports": {PORT: [PID, ...]}, "sent": N, "scans": N, "pids": {PID: CMDLINE}}`` (every port it
found and who held it; every process it saw in the tree). What another local user can do to a rig on a port,
short of the token.
"""

import json
import os
import random
import select
import socket
import sys
import time

#: Time between two scans of the tree, s.
RESCAN_S = 0.02
#: The UDP tables, and the loopback address to send to for each.
UDP_TABLES = {"/proc/net/udp": "127.0.0.1", "/proc/net/udp6": "::1"}
#: Every table of inet sockets (the rig must be in none).
INET_TABLES = tuple(UDP_TABLES) + ("/proc/net/tcp", "/proc/net/tcp6", "/proc/net/raw", "/proc/net/raw6")


def tree(root: int) -> dict[int, str]:
    """The processes of the tree of ``root`` (``root`` included), each with its command line."""
    children: dict[int, list[int]] = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue  # gone meanwhile
            children.setdefault(ppid, []).append(int(name))
    found, todo = {}, [root]
    while todo:
        pid = todo.pop()
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                found[pid] = f.read().replace(b"\0", b" ").decode("utf-8", "replace").strip()
        except OSError:
            continue
        todo.extend(children.get(pid, []))
    return found


def socket_inodes(pid: int) -> set[int]:
    """The inodes of the sockets ``pid`` holds open (empty if it is gone)."""
    inodes = set()
    try:
        names = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return inodes
    for name in names:
        try:
            target = os.readlink(f"/proc/{pid}/fd/{name}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[8:-1]))
    return inodes


def table(path: str) -> dict[int, int]:
    """``{inode: local port}`` of a /proc/net table of inet sockets (empty if the kernel has none)."""
    try:
        with open(path) as f:
            rows = f.read().splitlines()[1:]
    except FileNotFoundError:
        return {}
    out = {}
    for row in rows:
        fields = row.split()
        out[int(fields[9])] = int(fields[1].rsplit(":", 1)[1], 16)
    return out


def udp_ports(pids) -> dict[tuple[str, int], list[int]]:
    """``{(loopback address, port): [pid, ...]}`` of the UDP sockets that the processes ``pids`` hold."""
    tables = {address: table(path) for path, address in UDP_TABLES.items()}
    ports: dict[tuple[str, int], list[int]] = {}
    for pid in pids:
        for inode in socket_inodes(pid):
            for address, rows in tables.items():
                if inode in rows:
                    ports.setdefault((address, rows[inode]), []).append(pid)
    return ports


def main():
    root = int(sys.argv[1])
    rng = random.Random(16)
    junk = [rng.randbytes(rng.randrange(0, 60)) for _ in range(64)]
    found: dict[int, set[int]] = {}
    seen: dict[int, str] = {}
    sent = scans = 0
    senders = {address: socket.socket(socket.AF_INET6 if ":" in address else socket.AF_INET, socket.SOCK_DGRAM)
               for address in UDP_TABLES.values()}
    while not select.select([sys.stdin], [], [], 0)[0]:
        pids = tree(root)
        pids.pop(os.getpid(), None)
        for pid, cmdline in pids.items():  # an exited process (a zombie) has an empty command line: keep the first
            if cmdline or pid not in seen:
                seen[pid] = cmdline
        ports = udp_ports(pids)
        scans += 1
        for (address, port), holders in ports.items():
            found.setdefault(port, set()).update(holders)
        end = time.monotonic() + RESCAN_S
        if not ports:
            time.sleep(RESCAN_S)
        while ports and time.monotonic() < end:
            for address, port in ports:
                try:
                    senders[address].sendto(junk[sent % len(junk)], (address, port))
                    sent += 1
                except OSError:
                    pass  # a port closed meanwhile, a full buffer
    print(json.dumps({"ports": {port: sorted(h) for port, h in found.items()}, "sent": sent, "scans": scans,
                      "pids": seen}), flush=True)


if __name__ == "__main__":
    main()
