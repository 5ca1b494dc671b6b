"""Emulators: the far end of a pty or a loopback UDP socket, speaking a device's wire protocol.

They sit below the real driver (the driver opens the pty path like any serial port), so
tests and ``interact emulate`` exercise the real decoding, handshake and reconnect code.
"""

# driver scheme -> "module:Class" of its emulator (``interact emulate SCHEME``)
EMULATORS: dict[str, str] = {
    "bota": "devices.emulators.bota:BotaEmulator",
    "robotiq-ft300": "devices.emulators.robotiq:RobotiqEmulator",
    "optoforce": "devices.emulators.optoforce:OptoForceEmulator",
    "ati-serial": "devices.emulators.ati_serial:ATISerialEmulator",
    "ati-netft": "devices.emulators.ati_netft:NetFTEmulator",
    "line": "devices.emulators.line:LineEmulator",
    "diy-handle": "devices.emulators.diy_handle:DIYHandleEmulator",
    "inverse3": "devices.emulators.inverse3:Inverse3Emulator",
}


def emulator_class(scheme: str) -> type:
    """The emulator class for a driver scheme; ValueError names the known ones."""
    import importlib

    if scheme not in EMULATORS:
        raise ValueError(f"no emulator for {scheme!r} (known: {', '.join(EMULATORS)})")
    module, _, attr = EMULATORS[scheme].partition(":")
    return getattr(importlib.import_module(module), attr)
