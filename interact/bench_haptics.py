"""``interact bench haptics``: what a haptic handle costs the 1 kHz loop.

The coupling's share of a world step (one proxy), the Falcon's per-sample work (frame
decode, forward kinematics tracking the last position, J^T F motor commands), and the
decoders of the HID / serial protocols of the haptic-device issue (frames per second).
"""

from __future__ import annotations

import argparse
import struct
from typing import Any


def run(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np

    from common.timing import calls_per_second
    from devices.drivers import falcon_kinematics as kin
    from devices.drivers.diy_handle import STATE, FrameParser, encode_frame, state_payload
    from devices.drivers.falcon import decode_frame
    from devices.drivers.falcon import encode_frame as falcon_frame
    from devices.drivers.godirect import FrameAssembler, checksum, frame_to_reports
    from devices.drivers.spacemouse import parse_report
    from sim.config import load_sim_config
    from sim.coupling import CouplingConfig, VirtualCoupling, proxies
    from sim.world import World

    s = args.seconds
    cfg = load_sim_config()
    bare = World(cfg, 1)
    cc = CouplingConfig()
    world = World(cfg, 1, proxies=proxies([cc]))
    cp = VirtualCoupling(world, [cc])
    cp.set_handle(0, [0.0, 0.0, -0.01], [0.0, 0.0, 0.0])
    world_hz = calls_per_second(bare.step, s)
    coupled_hz = calls_per_second(cp.step, s)

    p = np.array([0.01, -0.02, 0.12])
    theta, _ = kin.inverse(p)
    enc = np.round(kin.angle_to_encoder(theta))
    angles = kin.encoder_to_angle(enc)
    frame = falcon_frame(enc.astype(np.int64), 0x70)
    fk_hz = calls_per_second(lambda: kin.forward(angles, p + 2e-5, tol=1e-6), s)  # as the driver
    cmd_hz = calls_per_second(lambda: kin.motor_commands(p, np.array([1.0, 2.0, 3.0])), s)
    decode_hz = calls_per_second(lambda: decode_frame(frame), s)

    values = struct.pack("<4f", 1.0, 2.0, 3.0, 4.0)
    meas = bytearray([0x20, 9 + 16, 0, 0, 0x06, 0x1E, 0x00, 1, 0]) + values
    meas[3] = checksum(meas)
    reports = frame_to_reports(bytes(meas), host=False) * 100
    asm = FrameAssembler()

    def gdx() -> None:
        for r in reports:
            asm.feed(r)

    gdx_hz = calls_per_second(gdx, s) * len(reports)

    stream = b"".join(encode_frame(STATE, k, state_payload(k, np.array([0.01]), np.zeros(1),
                                                          0, 0)) for k in range(200))
    parser = FrameParser()
    diy_hz = calls_per_second(lambda: parser.feed(stream), s) * 200
    report = bytes.fromhex("01 12 00 00 00 f8 00")
    sm_hz = calls_per_second(lambda: parse_report(report), s)
    return {
        "world_steps_per_s": world_hz,
        "coupled_steps_per_s": coupled_hz,
        "coupling_us_per_step": 1e6 / coupled_hz - 1e6 / world_hz,
        "falcon_fk_us": 1e6 / fk_hz,
        "falcon_motor_commands_us": 1e6 / cmd_hz,
        "falcon_decode_us": 1e6 / decode_hz,
        "godirect_frames_per_s": gdx_hz,
        "diy_handle_frames_per_s": diy_hz,
        "spacemouse_reports_per_s": sm_hz,
    }


def format_table(r: dict[str, Any]) -> str:
    return "\n".join([
        f"world step, 1 character          {r['world_steps_per_s']:10.0f} /s",
        f"  + 1 coupled proxy               {r['coupled_steps_per_s']:10.0f} /s "
        f"({r['coupling_us_per_step']:+.1f} us per step)",
        f"Falcon forward kinematics         {r['falcon_fk_us']:10.1f} us per sample",
        f"Falcon J^T F motor commands       {r['falcon_motor_commands_us']:10.1f} us",
        f"Falcon frame decode               {r['falcon_decode_us']:10.1f} us",
        f"Go Direct measurement frames      {r['godirect_frames_per_s']:10.0f} /s",
        f"diy-handle STATE frames (1 DoF)   {r['diy_handle_frames_per_s']:10.0f} /s",
        f"SpaceMouse reports                {r['spacemouse_reports_per_s']:10.0f} /s",
    ])
