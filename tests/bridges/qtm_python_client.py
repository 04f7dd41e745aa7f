"""A QTM client built on Qualisys' own Python SDK (qtm_rt, ../shared/peers/qualisys_python_sdk
on PYTHONPATH), for the serve qtm tests: connects, reads the General and 3D parameters,
streams frames and prints what the SDK decoded, one line each:
  state S / byteorder TEXT / frequency F / labels N / label NAME / streaming /
  frame NUMBER x y z [residual] ...
Usage: qtm_python_client.py HOST PORT FRAMES 3d|3dres [RECONNECT_AFTER]
"""
import asyncio
import sys
import xml.etree.ElementTree as ET

import qtm_rt


def fmt(v):
    return "nan" if v != v else "%.9g" % v


async def start(host, port, component, queue):
    connection = await qtm_rt.connect(host, port=port, version="1.25")
    if connection is None:
        print("error connect", flush=True)
        sys.exit(1)
    state = await connection.get_state()
    print("state %d" % state.value)
    print("byteorder %s" % (await connection.byte_order()).decode())
    general = ET.fromstring(await connection.get_parameters(parameters=["general"]))
    print("frequency %s" % general.find("./General/Frequency").text)
    three_d = ET.fromstring(await connection.get_parameters(parameters=["3d"]))
    names = [e.text for e in three_d.findall("./The_3D/Label/Name")]
    print("labels %s" % three_d.find("./The_3D/Labels").text)
    for name in names:
        print("label %s" % name)

    def on_packet(packet):
        queue.put_nowait(packet)

    # The SDK resolves stream_frames on the first data packet.
    asyncio.ensure_future(
        connection.stream_frames(frames="allframes", components=[component], on_packet=on_packet))
    print("streaming", flush=True)
    return connection


async def main():
    host, port, frames, component = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    reconnect_after = int(sys.argv[5]) if len(sys.argv) > 5 else -1
    queue = asyncio.Queue()
    connection = await start(host, port, component, queue)
    got = 0
    since_connect = 0
    while got < frames:
        packet = await asyncio.wait_for(queue.get(), timeout=10)
        if component == "3dres":
            _, markers = packet.get_3d_markers_residual()
            values = [" ".join(fmt(v) for v in (m.x, m.y, m.z, m.residual)) for m in markers]
        else:
            _, markers = packet.get_3d_markers()
            values = [" ".join(fmt(v) for v in (m.x, m.y, m.z)) for m in markers]
        print(" ".join(["frame %d" % packet.framenumber] + values))
        got += 1
        since_connect += 1
        if since_connect == reconnect_after:
            print("disconnecting", flush=True)
            connection.disconnect()
            await asyncio.sleep(0.05)
            queue = asyncio.Queue()
            connection = await start(host, port, component, queue)
            since_connect = -(10**9)
    await connection.stream_frames_stop()
    connection.disconnect()
    sys.stdout.flush()


if __name__ == "__main__":
    asyncio.run(main())
