#!/usr/bin/env python3
"""A TCP relay that adds a fixed delay each way: what scripts/two_hosts.sh puts on the link
between its two namespaces where the kernel has no netem (no sch_netem, no modules to load).

    delay_link.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_MS

Every chunk read from one side is written to the other DELAY_MS after it was read, in order.
It adds the delay to every byte's path, but it ends TCP at both ends. TCP's ACK clock therefore
runs over the fast hops, not over the delayed path. A delayed link would make slow start after
an idle spell take more round trips for a large transfer. Prints one line per connection to
stderr.
"""
import asyncio
import sys
import time


async def pipe(reader, writer, delay_s):
    queue = asyncio.Queue()

    async def release():
        while True:
            at, data = await queue.get()
            if data is None:
                break
            wait = at + delay_s - time.monotonic()
            if wait > 0:
                await asyncio.sleep(wait)
            writer.write(data)
            await writer.drain()
        writer.close()

    sender = asyncio.create_task(release())
    try:
        while True:
            data = await reader.read(65536)
            if not data:
                break
            queue.put_nowait((time.monotonic(), data))
    except (ConnectionError, OSError):
        pass
    queue.put_nowait((time.monotonic(), None))
    try:
        await sender
    except (ConnectionError, OSError):
        pass


async def main():
    (lhost, lport), (thost, tport) = (a.rsplit(":", 1) for a in sys.argv[1:3])
    delay_s = float(sys.argv[3]) / 1e3

    async def serve(client_reader, client_writer):
        try:
            up_reader, up_writer = await asyncio.open_connection(thost, int(tport))
        except OSError as e:
            print(f"delay_link: cannot reach {thost}:{tport}: {e}", file=sys.stderr, flush=True)
            client_writer.close()
            return
        print(f"delay_link: connection relayed to {thost}:{tport}, {delay_s * 1e3:g} ms each way",
              file=sys.stderr, flush=True)
        await asyncio.gather(pipe(client_reader, up_writer, delay_s),
                             pipe(up_reader, client_writer, delay_s))

    server = await asyncio.start_server(serve, lhost, int(lport))
    async with server:
        await server.serve_forever()


if __name__ == "__main__":
    asyncio.run(main())
