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
}
