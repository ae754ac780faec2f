"""Serial devices for MAVLink: the connection strings that name one, opening one, and the
errors a user can act on. The only module that imports pyserial.

A connection string names a serial device when it is

- ``serial://DEV[:BAUD]`` or ``serial:DEV[:BAUD]`` (MAVSDK's form: ``serial:///dev/ttyUSB0:57600``),
- ``DEV,BAUD`` (pymavlink's form: ``/dev/ttyUSB0,57600``),
- ``DEV`` or ``DEV:BAUD`` where ``DEV`` is under ``/dev/``, a Windows ``COMn`` port, or any
  existing character device.

Anything else (``udpin:``, ``tcp:``, a file) is not a serial device (``parse_serial`` returns
None). The baud is the string's, else the one given, else ``DEFAULT_BAUD``: 57600, what
ArduPilot's telemetry ports run at by default (``SERIAL1_BAUD`` / ``SERIAL2_BAUD`` = 57) and
PX4's TELEM1; PX4's companion port TELEM2 is usually 921600 (``SER_TEL2_BAUD``); a USB link
(``/dev/ttyACM0``, CDC ACM) ignores the baud. Both given and different is an error.

``SerialPort`` opens the device raw (8N1, no flow control), non-blocking to read, and holds
an exclusive lock on it (``flock``, as pyserial's ``exclusive=True``), so a second program
using the same lock is refused with "busy" instead of both reading half the bytes. Writes
never hold the caller's loop for long: a packet that would queue behind more than
``MAX_QUEUED_S`` of line time (a saturated UART: MAVLink asked for more than the baud
carries) is dropped whole and counted (``serial_dropped``), as a full UART buffer drops
bytes; a device that takes no byte for ``WRITE_TIMEOUT_S`` (nobody reads the far end of a
pseudo-terminal, a hung USB device) drops the rest of that packet, counted the same way.

Every failure to open is a ``SerialError`` of one line naming the device: missing, not a
serial device, no permission, busy, or a baud rate the device refuses.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import stat
from dataclasses import dataclass

import serial

from avdm_common.errors import AVDMError, ConfigError

__all__ = [
    "DEFAULT_BAUD",
    "MAX_BAUD",
    "SerialError",
    "SerialPort",
    "SerialSpec",
    "check_baud",
    "parse_serial",
    "probe",
    "serial_for",
]

DEFAULT_BAUD = 57600  # ArduPilot's telemetry ports and PX4's TELEM1 (PX4 TELEM2: 921600; USB: any)
MAX_BAUD = 20_000_000  # above any UART a flight controller has (12 Mbaud FTDI, 3 Mbaud STM32 at most)
MAX_QUEUED_S = 0.1  # a packet that would wait behind more than this much line time is dropped
WRITE_TIMEOUT_S = 0.1  # a device that takes no byte for this long: the rest of the packet is dropped
_WINDOWS_PORT = re.compile(r"(?i)^COM\d+$")


class SerialError(AVDMError, OSError):
    """A serial device cannot be used (missing, not a tty, no permission, busy, bad baud)."""


@dataclass(frozen=True)
class SerialSpec:
    """A serial device and the baud rate (bits/s) to run it at."""

    device: str
    baud: int

    @property
    def url(self) -> str:
        """The device as a connection string both backends understand (MAVSDK's form)."""
        return f"serial://{self.device}:{self.baud}"


def check_baud(baud: object, where: str = "baud") -> int:
    """``baud`` as a positive whole number of bits/s up to ``MAX_BAUD``, else ``ConfigError``
    (its message starts with ``where``, if any)."""
    text = str(baud).strip() if isinstance(baud, int | str) and not isinstance(baud, bool) else ""
    if not text.isdigit() or not 0 < int(text) <= MAX_BAUD:
        raise ConfigError((f"{where}: " if where else "") + f"a baud rate is a whole number of bits/s in [1, {MAX_BAUD}] "
                          f"(57600, 115200, 921600), got {baud!r}")  # fmt: skip
    return int(text)


def _is_device(path: str) -> bool:
    if path.startswith("/dev/") or _WINDOWS_PORT.match(path):
        return True
    try:
        return stat.S_ISCHR(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False


def _split_baud(text: str) -> tuple[str, str | None]:
    """``DEV:BAUD`` as (DEV, BAUD) when the tail is digits and the whole is no existing path
    (``/dev/serial/by-path/...:1.0-port0`` is a device name, colons and all)."""
    if os.path.exists(text):
        return text, None
    device, sep, tail = text.rpartition(":")
    return (device, tail) if sep and device and tail.isdigit() else (text, None)


def parse_serial(url: str, baud: int | None = None) -> SerialSpec | None:
    """The serial device a connection string names, with its baud; None if it names none.

    ``baud`` is used when the string carries none (default ``DEFAULT_BAUD``); a string with a
    different baud, or a malformed one, raises ``ConfigError``.
    """
    text = url.strip()
    given = check_baud(baud) if baud is not None else None
    in_url: str | None
    if text.lower().startswith("serial:"):
        rest = text[len("serial:") :]
        rest = rest[2:] if rest.startswith("//") else rest
        if not rest:
            raise ConfigError(f"a serial connection is serial://DEVICE[:BAUD] (serial:///dev/ttyUSB0:57600), got {url!r}")
        device, in_url = _split_baud(rest)
    elif "," in text and not os.path.exists(text):  # pymavlink's DEVICE,BAUD
        device, _, in_url = text.rpartition(",")
        if not _is_device(device):
            return None
    else:
        device, in_url = _split_baud(text)
        if not _is_device(device):
            return None
    if in_url is None:
        return SerialSpec(device, given if given is not None else DEFAULT_BAUD)
    from_url = check_baud(in_url, f"the baud in {url!r}")
    if given is not None and given != from_url:
        raise ConfigError(f"{url!r} says {from_url} baud and {given} was also given: give the baud once")
    return SerialSpec(device, from_url)


def serial_for(url: str, baud: int | None = None) -> SerialSpec | None:
    """``parse_serial``, and a ``ConfigError`` for a baud given with a URL that names no serial device."""
    spec = parse_serial(url, baud)
    if spec is None and baud is not None:
        raise ConfigError(f"a baud rate applies to a serial device (/dev/ttyUSB0, COM3); {url!r} is not one")
    return spec


def _errno(exc: BaseException | None) -> int | None:
    """The OS error number behind ``exc``: its own, or (pyserial wraps a termios.error in a
    message) the one of the exception it was raised from."""
    while exc is not None:
        code = getattr(exc, "errno", None)
        if code is None and exc.args and isinstance(exc.args[0], int):
            code = exc.args[0]
        if code is not None:
            return int(code)
        exc = exc.__cause__ or exc.__context__
    return None


def _open_error(device: str, exc: BaseException) -> SerialError:
    code = _errno(exc)
    if code == errno.ENOENT:
        why = "no such device (is it plugged in? ls /dev/ttyUSB* /dev/ttyACM* /dev/serial/by-id/)"
    elif code in (errno.EACCES, errno.EPERM):
        why = "permission denied (on Linux: add yourself to the dialout group, then log in again)"
    elif code in (errno.EBUSY, errno.EAGAIN, errno.EWOULDBLOCK):
        why = "busy: another program has it open (fuser -v DEVICE; MAVProxy, a ground station, ModemManager?)"
    elif code in (errno.ENOTTY, errno.ENXIO, errno.ENODEV, errno.EISDIR):
        why = "not a serial device (or its driver is gone)"
    elif code is not None:
        why = os.strerror(code)
    else:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return SerialError(f"serial device {device}: {why.replace('DEVICE', device)}")


def probe(spec: SerialSpec) -> None:
    """Raise a one-line ``SerialError`` unless ``spec.device`` exists, is a terminal device
    this user may open, and nobody holds its exclusive lock; opens nothing for good (a
    program that opens the device itself, MAVSDK, is told before it tries)."""
    try:
        fd = os.open(spec.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError as exc:
        raise _open_error(spec.device, exc) from None
    try:
        if not os.isatty(fd):
            raise _open_error(spec.device, OSError(errno.ENOTTY, "not a tty"))
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            raise _open_error(spec.device, exc) from None
    finally:
        os.close(fd)  # the lock goes with it


class SerialPort:
    """An open serial device: ``read`` (never blocks), ``write`` (drops rather than stalls), ``close``."""

    def __init__(self, spec: SerialSpec) -> None:
        self.spec = spec
        self.dropped = 0  # packets dropped whole: the line was saturated or the device took nothing
        try:
            # opened at 1200 baud, then set: some Linux drivers miss the first setting (as pymavlink does it)
            self._port = serial.Serial(spec.device, 1200, timeout=0, write_timeout=WRITE_TIMEOUT_S, exclusive=True,
                                       dsrdtr=False, rtscts=False, xonxoff=False)  # fmt: skip
        except (serial.SerialException, OSError, ValueError) as exc:
            raise _open_error(spec.device, exc) from None
        fd = self._port.fileno()
        if not os.isatty(fd):
            self.close()
            raise _open_error(spec.device, OSError(errno.ENOTTY, "not a tty"))
        try:
            self._port.baudrate = spec.baud
        except (serial.SerialException, OSError, ValueError) as exc:
            self.close()
            raise SerialError(f"serial device {spec.device}: cannot run at {spec.baud} baud ({exc})") from None
        with contextlib.suppress(OSError):
            fcntl.fcntl(fd, fcntl.F_SETFD, fcntl.fcntl(fd, fcntl.F_GETFD) | fcntl.FD_CLOEXEC)
        self._max_queued_bytes = max(512, int(spec.baud / 10 * MAX_QUEUED_S))  # 10 bits a byte (8N1)

    def fileno(self) -> int:
        return int(self._port.fileno())

    def read(self, max_bytes: int = 65535) -> bytes:
        """What has arrived, at most ``max_bytes`` (b"" if nothing); ``OSError`` if the device is gone."""
        return bytes(self._port.read(max_bytes))

    def write(self, data: bytes) -> bool:
        """Sends ``data`` whole, or drops it whole (False) when the line is saturated."""
        try:
            if self._port.out_waiting + len(data) > self._max_queued_bytes:
                self.dropped += 1
                return False
        except (serial.SerialException, OSError):
            pass  # no output-queue ioctl (a pseudo-terminal): the write's timeout still bounds it
        try:
            self._port.write(data)
        except serial.SerialTimeoutException:
            self.dropped += 1
            return False
        return True

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._port.close()
